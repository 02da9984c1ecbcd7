"""POST /api/models/{id}/controller: the LQG design, its comparison, its exports, refusals."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig
from fastapi.testclient import TestClient
from lqg_plant import plant_model
from srv_helpers import model_document

from observer import ControllerDesignError, StateSpaceModel, model_from_document, model_to_document
from recordings.sim import closed_loop_modes, damping_loops, superattenuator_plant
from server.handlers import status_for
from server.services.controller import DesignRequest, design_controller
from server.services.models import StoredModel

PLANT = superattenuator_plant(0)
IP = {m.index: m.name for m in PLANT.modes if m.name.startswith("IP-")}


@pytest.fixture(scope="module")
def plant_doc() -> dict:
    return model_to_document(plant_model(PLANT), suspension="WE")


def _upload(client: TestClient, doc: dict) -> str:
    r = client.post("/api/models", json=doc)
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def _targets(client: TestClient, model_id: str, zeta: float) -> list[float | None]:
    modes = client.get(f"/api/models/{model_id}").json()["summary"]["modes"]
    return [zeta if m["frequency_hz"] < 0.1 else None for m in modes]


@pytest.fixture
def design(client: TestClient, plant_doc: dict) -> dict:
    mid = _upload(client, plant_doc)
    body = {"target_damping": _targets(client, mid, 0.15), "effort_limits": [1.0, 1.0, 1.0]}
    r = client.post(f"/api/models/{mid}/controller", json=body)
    assert r.status_code == 201, r.text
    return dict(r.json())


def test_design_damps_the_ip_modes_and_compares_with_the_operated_loops(design: dict) -> None:
    truth = closed_loop_modes(PLANT, damping_loops(PLANT))  # the simulator's operated modes
    modes = {m["index"]: m for m in design["modes"]}
    for i in IP:
        m = modes[i]
        assert m["target_damping"] == 0.15
        assert m["lqg_damping"] == pytest.approx(0.15, rel=0.1)
        assert m["siso_damping"] == pytest.approx(truth[i][1], rel=1e-3)
        assert m["open_damping"] < m["siso_damping"] < m["lqg_damping"]
    rob = design["robustness"]
    assert rob["disk_margin"] >= 0.5
    assert rob["disk_margin"] == min(rob["disk_margin_coils"], rob["disk_margin_sensors"])
    assert rob["siso_disk_margin"] > 1.0
    band = design["band_rms"]
    assert band["outputs"] == ["xLvdt", "zLvdt", "tyLvdt"]
    assert band["band_hz"] == [0.05, 0.5]
    assert all(v > 0 for v in band["lqg"] + band["siso"] + band["open"])
    # every closed-loop pole inside the unit circle, the IP ones among them
    poles = design["closed_loop_poles"]
    assert max(abs(complex(p["real"], p["imag"])) for p in poles) < 1.0
    assert any(abs(p["damping_ratio"] - 0.15) < 0.015 for p in poles)


def test_exports_reproduce_the_controller(client: TestClient, design: dict) -> None:
    ss = client.get(design["exports"]["statespace"])
    assert ss.status_code == 200
    assert "attachment" in ss.headers["content-disposition"]
    doc = ss.json()
    assert doc["format"] == "modescope.controller/1"
    assert doc["inputs"] == ["xLvdt", "zLvdt", "tyLvdt"]
    assert doc["outputs"] == ["xCorr", "zCorr", "tyCorr"]
    # SOS at another rate, against the state-space document at that rate
    url = design["exports"]["sos"].split("?")[0]
    sos = client.get(url, params={"rate_hz": 100.0}).json()
    ss100 = client.get(design["exports"]["statespace"].split("?")[0], params={"rate_hz": 100.0})
    d = ss100.json()
    assert sos["sample_rate_hz"] == d["sample_rate_hz"] == 100.0
    assert len(sos["pairs"]) == 9
    A, B, C, D = (np.asarray(d[k]) for k in "ABCD")
    f = np.linspace(0.01, 2.0, 50)
    for pair in sos["pairs"]:
        i, j = d["outputs"].index(pair["output"]), d["inputs"].index(pair["input"])
        _, h = sig.sosfreqz(np.asarray(pair["sos"]), worN=f, fs=100.0)
        z = np.exp(2j * np.pi * f / 100.0)
        ref = np.array([C[i] @ np.linalg.solve(zz * np.eye(len(A)) - A, B[:, j]) + D[i, j]
                        for zz in z])  # fmt: skip
        assert np.abs(h - ref).max() <= 1e-5 * max(np.abs(ref).max(), 1e-30)


def test_mode_weights_design_and_unknown_ids(client: TestClient, plant_doc: dict) -> None:
    mid = _upload(client, plant_doc)
    n = len(client.get(f"/api/models/{mid}").json()["summary"]["modes"])
    w = [0.0] * n
    r = client.post(f"/api/models/{mid}/controller", json={"mode_weights": w})
    assert r.status_code == 201, r.text
    assert all(m["lqg_damping"] == pytest.approx(m["open_damping"], rel=1e-3, abs=1e-6)
               for m in r.json()["modes"])  # fmt: skip
    assert client.post("/api/models/nope/controller", json={"mode_weights": w}).status_code == 404
    r = client.get(f"/api/models/{mid}/controller/nope/sos")
    assert r.status_code == 404
    assert "no controller" in r.json()["detail"]


def _refusal(client: TestClient, mid: str, body: dict) -> str:
    r = client.post(f"/api/models/{mid}/controller", json=body)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert isinstance(detail, str)
    return detail


def test_refusals_are_sentences(client: TestClient, plant_doc: dict) -> None:
    mid = _upload(client, plant_doc)
    tg = _targets(client, mid, 0.15)
    assert "expected" in _refusal(client, mid, {"target_damping": tg[:-1]})
    assert "one per coil" in _refusal(client, mid, {"target_damping": tg, "effort_limits": [1.0]})
    over = [1.5 if z else None for z in tg]
    assert "(0, 1]" in _refusal(client, mid, {"target_damping": over})
    assert "either" in _refusal(client, mid, {})
    assert "either" in _refusal(client, mid, {"target_damping": tg, "mode_weights": [0.0]})
    assert "names no mode" in _refusal(client, mid, {"target_damping": [None] * len(tg)})
    msg = _refusal(client, mid, {"target_damping": tg, "min_disk_margin": 0.99})
    assert "disk margin" in msg
    assert "mode_weights has shape" in _refusal(client, mid, {"mode_weights": [1.0, 2.0]})


def test_model_without_k_is_refused(client: TestClient) -> None:
    # the store takes no model without K (a model document carries its gain) ...
    doc = model_document()
    doc.pop("K")
    doc.pop("noise_covariance", None)
    r = client.post("/api/models", json=doc)
    assert r.status_code == 422
    assert "needs K" in r.json()["detail"]
    # ... and the design refuses one, should it get there, with a sentence (422)
    m = model_from_document(model_document())
    bare = StateSpaceModel(m.A, m.B, m.C, m.D, m.dt_s, input_names=m.input_names,
                           output_names=m.output_names)  # fmt: skip
    req = DesignRequest(None, [1.0, 1.0], None, None, 0.5, (0.05, 0.5))
    with pytest.raises(ControllerDesignError, match="no K") as exc:
        design_controller(StoredModel("m", {}, {}, bare), req)
    assert status_for(exc.value) == 422


def test_unstabilisable_model_is_refused(client: TestClient) -> None:
    doc = model_document()
    B = np.asarray(doc["B"])
    B[2:] = 0.0  # the second mode is not reachable from the coil
    doc["B"] = B.tolist()
    mid = _upload(client, doc)
    modes = client.get(f"/api/models/{mid}").json()["summary"]["modes"]
    tg = [0.3 if m["frequency_hz"] > 1.0 else None for m in modes]
    assert "not reachable" in _refusal(client, mid, {"target_damping": tg})
