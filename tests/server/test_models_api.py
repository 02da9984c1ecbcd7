"""The model store through REST: upload in every format, list, fetch, delete, bad input."""

from __future__ import annotations

import io
import json
import pickle

import numpy as np
import pytest
import scipy.io
from fastapi.testclient import TestClient
from srv_helpers import MODES_HZ, model_document

from server.app import create_app
from server.settings import Settings


def _post_json(client: TestClient, doc: object) -> object:
    return client.post(
        "/api/models", content=json.dumps(doc), headers={"content-type": "application/json"}
    )


def test_health(client: TestClient) -> None:
    r = client.get("/api/health")
    assert r.status_code == 200
    assert r.json()["status"] == "ok"


def test_upload_json_summarises_modes(client: TestClient) -> None:
    r = client.post("/api/models", json=model_document())
    assert r.status_code == 201, r.text
    s = r.json()
    assert s["order"] == 4
    assert s["observable"] is True
    freqs = sorted(m["frequency_hz"] for m in s["modes"])
    np.testing.assert_allclose(freqs, [f for f, _ in MODES_HZ], rtol=1e-6)
    damp = [m["damping_ratio"] for m in sorted(s["modes"], key=lambda m: m["frequency_hz"])]
    np.testing.assert_allclose(damp, [z for _, z in MODES_HZ], rtol=1e-4)
    assert len(s["hankel_singular_values"]) == 4
    assert s["hankel_singular_values"] == sorted(s["hankel_singular_values"], reverse=True)
    # list, fetch, delete, fetch again
    assert [m["id"] for m in client.get("/api/models").json()] == [s["id"]]
    got = client.get(f"/api/models/{s['id']}").json()
    assert got["document"]["format"] == "modescope.model/1"
    np.testing.assert_allclose(got["document"]["A"], model_document()["A"])
    assert client.delete(f"/api/models/{s['id']}").status_code == 204
    assert client.get(f"/api/models/{s['id']}").status_code == 404


def test_stored_model_survives_restart(settings: Settings) -> None:
    with TestClient(create_app(settings)) as c:
        mid = c.post("/api/models", json=model_document()).json()["id"]
    with TestClient(create_app(settings)) as c:
        assert c.get(f"/api/models/{mid}").status_code == 200


def test_process_and_measurement_noise_solve_the_riccati_equation(client: TestClient) -> None:
    doc = model_document()
    del doc["K"], doc["noise_covariance"]
    doc["process_noise"] = (1e-3 * np.eye(4)).tolist()
    doc["measurement_noise"] = (1e-2 * np.eye(2)).tolist()
    r = client.post("/api/models", json=doc)
    assert r.status_code == 201, r.text
    K = np.array(client.get(f"/api/models/{r.json()['id']}").json()["document"]["K"])
    np.testing.assert_allclose(K, model_document()["K"], rtol=1e-6, atol=1e-9)


def _multipart(client: TestClient, name: str, data: bytes) -> object:
    return client.post("/api/models", files={"file": (name, data, "application/octet-stream")})


def test_upload_npz_and_mat(client: TestClient) -> None:
    doc = model_document()
    buf = io.BytesIO()
    np.savez(
        buf,
        **{
            k: np.asarray(v)
            for k, v in doc.items()
            if k in "ABCDK" or k in ("noise_covariance", "sample_rate_hz")
        },
    )
    r = _multipart(client, "m.npz", buf.getvalue())
    assert r.status_code == 201, r.text
    buf = io.BytesIO()
    scipy.io.savemat(
        buf,
        {k: np.asarray(doc[k]) for k in "ABCDK"}
        | {"Ts": 1 / doc["sample_rate_hz"], "NoiseVariance": np.asarray(doc["noise_covariance"])},
    )
    r = _multipart(client, "m.mat", buf.getvalue())
    assert r.status_code == 201, r.text
    assert r.json()["order"] == 4


@pytest.mark.parametrize(
    ("body", "status", "words"),
    [
        (b"{not json", 400, "not valid JSON"),
        (json.dumps([1, 2]).encode(), 422, "JSON object"),
        (json.dumps(model_document(A=[[1.0, 2.0]])).encode(), 422, "A"),
        (json.dumps(model_document(C=[[1.0] * 3] * 2)).encode(), 422, "C has shape"),
        (json.dumps(model_document(A=(np.eye(4) * 1.01).tolist())).encode(), 422, "unstable"),
        (json.dumps(model_document(K=None, noise_covariance=None)).encode(), 422, "process_noise"),
        (json.dumps(model_document(C=np.zeros((2, 4)).tolist())).encode(), 422, "observable"),
        (
            json.dumps(model_document(B=[[float("nan")], [0.0], [0.0], [1.0]])).encode(),
            422,
            "non-finite",
        ),
    ],
)
def test_bad_json_documents(client: TestClient, body: bytes, status: int, words: str) -> None:
    r = client.post("/api/models", content=body, headers={"content-type": "application/json"})
    assert r.status_code == status, r.text
    assert words.lower() in r.json()["detail"].lower()
    assert client.get("/api/models").json() == []
    assert client.get("/api/health").status_code == 200


def test_bad_files(client: TestClient) -> None:
    buf = io.BytesIO()
    np.savez(buf, A=np.array([{"evil": 1}], dtype=object))
    r = _multipart(client, "evil.npz", buf.getvalue())
    assert r.status_code == 422
    assert "pickle" in r.json()["detail"].lower() or "numeric" in r.json()["detail"].lower()
    r = _multipart(client, "x.npz", pickle.dumps({"A": 1}))
    assert r.status_code == 422
    r = _multipart(client, "x.mat", np.random.default_rng(0).bytes(300))
    assert r.status_code == 422
    r = _multipart(client, "x.txt", b"hello")
    assert r.status_code == 415
    r = _multipart(client, "big.json", b" " * 300_000)
    assert r.status_code == 413
    r = client.post("/api/models", content=b"A=1", headers={"content-type": "text/plain"})
    assert r.status_code == 415
    r = client.post("/api/models", data={"nofile": "1"})
    assert r.status_code in (400, 415)
    assert client.get("/api/models").json() == []


def test_unknown_ids(client: TestClient) -> None:
    for path in ("/api/models/nope", "/api/models/../etc", "/api/recordings/nope"):
        r = client.get(path)
        assert r.status_code == 404
        assert "detail" in r.json()
    assert client.delete("/api/models/abc").status_code == 404


def test_token_guards_changes(tmp_path: object, settings: Settings) -> None:
    s = settings.model_copy(update={"token": "s3cret"})
    with TestClient(create_app(s)) as c:
        assert c.get("/api/health").status_code == 200
        r = c.post("/api/models", json=model_document())
        assert r.status_code == 401
        assert "Bearer" in r.json()["detail"]
        r = c.post("/api/models", json=model_document(), headers={"Authorization": "Bearer wrong"})
        assert r.status_code == 401
        r = c.post("/api/models", json=model_document(), headers={"Authorization": "Bearer s3cret"})
        assert r.status_code == 201
        assert c.get("/api/models").status_code == 200


def test_placeholder_page(client: TestClient) -> None:
    r = client.get("/")
    assert r.status_code == 200
    assert "modescope" in r.text


def _complex(m: dict[str, list[object]]) -> np.ndarray:
    return np.asarray(m["re"], dtype=float) + 1j * np.asarray(m["im"], dtype=float)


def test_model_response_matches_python_control(client: TestClient) -> None:
    import control

    import observer

    mid = client.post("/api/models", json=model_document()).json()["id"]
    r = client.get(
        f"/api/models/{mid}/response", params={"f_min_hz": 0.01, "f_max_hz": 4.0, "n": 50}
    )
    assert r.status_code == 200, r.text
    body = r.json()
    f = np.asarray(body["freq_hz"])
    np.testing.assert_allclose(f, np.logspace(-2, np.log10(4.0), 50))
    assert body["inputs"] == ["xCorr"]
    assert body["outputs"] == ["xLvdt", "zLvdt"]
    model = observer.model_from_document(model_document())
    # The oracle: python-control's frequency response of the same discrete system.
    want = control.frequency_response(observer.to_control(model), 2 * np.pi * f).frdata
    H = _complex(body["response"])
    assert H.shape == (2, 1, 50)
    np.testing.assert_allclose(H, want.reshape(2, 1, 50), rtol=1e-5, atol=1e-9)
    # Fig. 6: input to each modal state, from python-control on the modal form with C = I;
    # and the defining equation, the outputs are C_modal times the modal states plus D.
    mm = observer.modal_form(model).model
    Hm = _complex(body["modal_response"])
    assert Hm.shape == (4, 1, 50)
    modal_sys = control.ss(mm.A, mm.B, np.eye(4), np.zeros((4, 1)), mm.dt_s)
    want_m = control.frequency_response(modal_sys, 2 * np.pi * f).frdata.reshape(4, 1, 50)
    np.testing.assert_allclose(Hm, want_m, rtol=1e-5, atol=1e-9)
    recombined = np.einsum("os,sif->oif", mm.C, Hm) + mm.D[:, :, None]
    np.testing.assert_allclose(recombined, H, rtol=1e-4, atol=1e-8)
    # Each mode names its states; every mode peaks in its own states near its frequency.
    modes = body["modes"]
    assert sorted(i for md in modes for i in md["states"]) == [0, 1, 2, 3]
    for md, (f0, _) in zip(sorted(modes, key=lambda m: m["frequency_hz"]), MODES_HZ, strict=True):
        assert md["frequency_hz"] == pytest.approx(f0, rel=1e-6)
        assert md["is_real"] is False
        mag = np.sqrt(np.sum(np.abs(Hm[md["states"], 0, :]) ** 2, axis=0))
        assert f[np.argmax(mag)] == pytest.approx(f0, rel=0.1)


def test_model_response_default_grid_and_bad_queries(client: TestClient) -> None:
    mid = client.post("/api/models", json=model_document()).json()["id"]
    body = client.get(f"/api/models/{mid}/response").json()
    f = np.asarray(body["freq_hz"])
    assert f.size >= 2
    assert f[-1] == pytest.approx(0.45 * 10.0)  # FS_HZ = 10: up to 0.45 fs, below Nyquist
    assert np.all(np.diff(f) > 0)
    cases = [
        ({"n": 1}, "n is 1"),
        ({"n": 100_000}, "2 to"),
        ({"f_max_hz": 6.0}, "Nyquist"),
        ({"f_min_hz": 0}, "f_min_hz"),
        ({"f_min_hz": -1}, "positive"),
        ({"f_min_hz": "nan"}, "f_min_hz"),
        ({"f_min_hz": 2.0, "f_max_hz": 1.0}, "below f_max_hz"),
        ({"n": "many"}, "n"),
    ]
    for params, words in cases:
        r = client.get(f"/api/models/{mid}/response", params=params)
        assert r.status_code == 422, (params, r.text)
        assert words in r.json()["detail"], (params, r.json())
    r = client.get("/api/models/nope/response")
    assert r.status_code == 404
    assert "nope" in r.json()["detail"]


# One reader for every upload format (observer.load_model_file): the server's own .mat and
# .npz readers, deleted with this test, wanted K and D in a .mat (the contract and the
# JSON document do not); a .mat without NoiseVariance is what idss means by it (the identity).
_MAT_NAMES = {"noise_covariance": "NoiseVariance", "inputs": "InputName", "outputs": "OutputName"}


def _upload_as(client: TestClient, fmt: str, doc: dict[str, object]) -> object:
    if fmt == "json":
        return client.post("/api/models", json=doc)
    arrays = {
        k: np.asarray(v)
        for k, v in doc.items()
        if k not in ("format", "sample_rate_hz") and v is not None
    }
    buf = io.BytesIO()
    if fmt == "npz":
        np.savez(buf, sample_rate_hz=np.asarray(doc["sample_rate_hz"]), **arrays)
    else:
        mat = {_MAT_NAMES.get(k, k): v for k, v in arrays.items()}
        for key in ("inputs", "outputs"):  # cell arrays of names, as idss exports them
            if key in doc:
                mat[_MAT_NAMES[key]] = np.asarray(doc[key], dtype=object)
        scipy.io.savemat(buf, {**mat, "Ts": 1.0 / float(doc["sample_rate_hz"])})
    return _multipart(client, f"m.{fmt}", buf.getvalue())


def _without(*keys: str, **extra: object) -> dict[str, object]:
    doc: dict[str, object] = {k: v for k, v in model_document().items() if k not in keys}
    return {**doc, **extra}


@pytest.mark.parametrize("fmt", ["json", "npz", "mat"])
def test_every_format_requires_the_same_keys(client: TestClient, fmt: str) -> None:
    want = _upload_as(client, "json", model_document()).json()
    # accepted alike: no D (zero), or the Riccati pair instead of K (the old .mat reader
    # refused both)
    q = {
        "process_noise": (1e-3 * np.eye(4)).tolist(),
        "measurement_noise": (1e-2 * np.eye(2)).tolist(),
    }
    for doc in (_without("D"), _without("K", "noise_covariance", **q)):
        r = _upload_as(client, fmt, doc)
        assert r.status_code == 201, (fmt, r.text)
        got = r.json()
        assert got["inputs"] == ["xCorr"]
        assert got["outputs"] == ["xLvdt", "zLvdt"]
        assert (got["name"], got["suspension"]) == ("test plant", "WE")
        np.testing.assert_allclose(
            [m["frequency_hz"] for m in got["modes"]],
            [m["frequency_hz"] for m in want["modes"]],
            rtol=1e-9,
        )
    # K without its noise covariance: a JSON or .npz document is refused, naming the key;
    # a .mat file means MATLAB's idss default NoiseVariance, the identity (CONTRACT
    # section 2 makes NoiseVariance optional there)
    r = _upload_as(client, fmt, _without("noise_covariance"))
    if fmt == "mat":
        assert r.status_code == 201, r.text
        stored = client.get(f"/api/models/{r.json()['id']}").json()["document"]
        np.testing.assert_array_equal(stored["noise_covariance"], np.eye(2))
    else:
        assert r.status_code == 422, (fmt, r.text)
        assert "noise_covariance" in r.json()["detail"]
        assert "only K" in r.json()["detail"]
    # refused alike, naming what is missing: no C
    r = _upload_as(client, fmt, _without("C", "outputs"))
    assert r.status_code == 422, (fmt, r.text)
    assert "lacks" in r.json()["detail"]
    assert "C" in r.json()["detail"]
