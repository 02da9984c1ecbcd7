"""diaggui references: upload, store, list, delete, and a model scored against them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from dtt_helpers import dtt_xml, dtt_xml_without_transfer_functions, dttxml
from fastapi.testclient import TestClient
from srv_helpers import FS_HZ, model_document, small_plant

from recordings.importers import channel_map_from_pattern
from server.settings import Settings

CMAP = channel_map_from_pattern("WE")
EXC = CMAP["xCorr"]
OUTS = {"xLvdt": CMAP["xLvdt"], "zLvdt": CMAP["zLvdt"]}
# DC and above Nyquist (5 Hz) are never scored; 0.05 .. 4.9 Hz are
FREQ = np.concatenate([[0.0], np.linspace(0.05, 4.9, 98), [6.0, 7.0]])
IN_BAND = (FREQ > 0) & (FREQ < FS_HZ / 2)


def plant_response(freq_hz: np.ndarray) -> np.ndarray:
    """Oracle: C (zI - A)^-1 B + D at z = exp(2 pi i f / fs), (2 outputs, n_freq)."""
    p = small_plant()
    n = p["A"].shape[0]
    out = np.empty((2, freq_hz.size), dtype=complex)
    for k, f in enumerate(freq_hz):
        z = np.exp(2j * np.pi * f / FS_HZ)
        out[:, k] = (p["C"] @ np.linalg.solve(z * np.eye(n) - p["A"], p["B"]) + p["D"])[:, 0]
    return out


def _upload(
    client: TestClient, data: bytes, name: str = "ref.xml", **fields: str
) -> dict[str, Any]:
    fields.setdefault("suspension", "WE")
    r = client.post("/api/references", files={"file": (name, data)}, data=fields)
    return {"status": r.status_code, "body": r.json()}


def _compare(client: TestClient, mid: str, rid: str) -> dict[tuple[str, str], dict[str, Any]]:
    r = client.get(f"/api/models/{mid}/compare", params={"reference": rid})
    assert r.status_code == 200, r.json()
    return {(c["output"], c["input"]): c for c in r.json()["cells"]}


@pytest.fixture
def model_id(client: TestClient) -> str:
    r = client.post("/api/models", json=model_document())
    assert r.status_code == 201
    return str(r.json()["id"])


def test_the_file_reads_back_with_dttxml(tmp_path: Path) -> None:
    H = plant_response(FREQ)
    path = tmp_path / "ref.xml"
    coh = np.full(FREQ.size, 0.97)
    path.write_bytes(dtt_xml(FREQ, EXC, {OUTS["xLvdt"]: H[0]}, {OUTS["xLvdt"]: coh}))
    access = dttxml().DiagAccess(str(path))
    tf = access.xfer(OUTS["xLvdt"], EXC)
    np.testing.assert_allclose(tf.FHz, FREQ, rtol=1e-6)
    np.testing.assert_allclose(tf.xfer, H[0], rtol=1e-6)
    np.testing.assert_allclose(tf.coh, coh, rtol=1e-6)


def test_upload_list_fetch_delete(client: TestClient, settings: Settings) -> None:
    H = plant_response(FREQ)
    xml = dtt_xml(FREQ, EXC, {OUTS["xLvdt"]: H[0], OUTS["zLvdt"]: H[1]})
    r = _upload(client, xml)
    assert r["status"] == 201, r
    s = r["body"]
    assert s["suspension"] == "WE"
    assert s["name"] == "ref.xml"
    assert [(c["output"], c["input"], c["n_freq"]) for c in s["cells"]] == [
        ("xLvdt", "xCorr", FREQ.size),
        ("zLvdt", "xCorr", FREQ.size),
    ]
    assert client.get("/api/references").json() == [s]
    detail = client.get(f"/api/references/{s['id']}").json()
    cell = detail["cells"][1]
    assert cell["channel_output"] == OUTS["zLvdt"]
    assert cell["coherence"] is None
    got = np.array(cell["re"]) + 1j * np.array(cell["im"])
    np.testing.assert_allclose(got, H[1], rtol=1e-6)
    assert client.delete(f"/api/references/{s['id']}").status_code == 204
    assert client.get(f"/api/references/{s['id']}").status_code == 404
    assert client.get("/api/references").json() == []
    assert client.delete(f"/api/references/{s['id']}").status_code == 404


def test_the_model_scores_zero_against_its_own_response(client: TestClient, model_id: str) -> None:
    H = plant_response(FREQ)
    rid = _upload(client, dtt_xml(FREQ, EXC, {OUTS["xLvdt"]: H[0], OUTS["zLvdt"]: H[1]}))
    cells = _compare(client, model_id, rid["body"]["id"])
    assert set(cells) == {("xLvdt", "xCorr"), ("zLvdt", "xCorr")}
    for c in cells.values():
        assert c["n_freq"] == IN_BAND.sum()
        assert c["f_min_hz"] == pytest.approx(0.05)
        assert c["f_max_hz"] == pytest.approx(4.9)
        # float32 storage of the file: ~1e-7 relative
        assert c["magnitude_error_db"] < 1e-5
        assert c["phase_error_deg"] < 1e-4


def test_a_known_gain_and_phase_error_is_measured(client: TestClient, model_id: str) -> None:
    H = plant_response(FREQ)
    # reference = model x 10^(-1.5/20) x exp(-10 deg): the model is 1.5 dB high, 10 deg ahead
    off = 10 ** (-1.5 / 20) * np.exp(-1j * np.radians(10.0))
    rid = _upload(client, dtt_xml(FREQ, EXC, {OUTS["xLvdt"]: H[0] * off, OUTS["zLvdt"]: H[1]}))
    cells = _compare(client, model_id, rid["body"]["id"])
    assert cells[("xLvdt", "xCorr")]["magnitude_error_db"] == pytest.approx(1.5, abs=1e-4)
    assert cells[("xLvdt", "xCorr")]["phase_error_deg"] == pytest.approx(10.0, abs=1e-3)
    assert cells[("zLvdt", "xCorr")]["magnitude_error_db"] < 1e-5


def test_only_the_coherent_band_counts_weighted_by_coherence(
    client: TestClient, model_id: str
) -> None:
    H = plant_response(FREQ)
    rng = np.random.default_rng(3)
    coh = rng.uniform(0.9, 1.0, FREQ.size)
    incoherent = (FREQ > 2.0) & (FREQ < 3.0)
    coh[incoherent] = 0.3  # below the 0.9 threshold: a wild reference there must not count
    err_db = rng.normal(0.0, 2.0, FREQ.size)
    err_deg = rng.normal(0.0, 5.0, FREQ.size)
    err_db[incoherent], err_deg[incoherent] = 40.0, 150.0
    ref = H[0] / (10 ** (err_db / 20) * np.exp(1j * np.radians(err_deg)))
    xml = dtt_xml(FREQ, EXC, {OUTS["xLvdt"]: ref}, {OUTS["xLvdt"]: coh})
    rid = _upload(client, xml)["body"]["id"]
    c = _compare(client, model_id, rid)[("xLvdt", "xCorr")]
    band = IN_BAND & ~incoherent
    w = coh[band].astype(np.float32)
    assert c["coherence"] is True
    assert c["n_freq"] == band.sum()
    want_db = np.sqrt(np.sum(w * err_db[band] ** 2) / w.sum())
    want_deg = np.sqrt(np.sum(w * err_deg[band] ** 2) / w.sum())
    assert c["magnitude_error_db"] == pytest.approx(want_db, rel=1e-4)
    assert c["phase_error_deg"] == pytest.approx(want_deg, rel=1e-4)


def test_a_file_without_transfer_functions_is_a_422(client: TestClient, settings: Settings) -> None:
    r = _upload(client, dtt_xml_without_transfer_functions(FREQ[1:50], EXC), name="psd.xml")
    assert r["status"] == 422
    assert "psd.xml" in r["body"]["detail"]
    assert "no transfer function" in r["body"]["detail"]
    assert client.get("/api/references").json() == []
    assert not list((settings.data_dir / "references").iterdir())


@pytest.mark.parametrize(
    ("name", "data", "fields", "status", "needle"),
    [
        ("ref.txt", b"x", {}, 415, "ref.txt"),
        ("ref.xml", b"<not xml", {}, 422, "not a diaggui"),
        ("ref.xml", b"x", {"suspension": ""}, 422, "suspension"),
        ("ref.xml", b"x", {"channels": "xCorr = 1"}, 422, "channels"),
    ],
)
def test_bad_uploads_are_refused_with_a_sentence(
    client: TestClient, name: str, data: bytes, fields: dict[str, str], status: int, needle: str
) -> None:
    r = _upload(client, data, name=name, **fields)
    assert r["status"] == status, r
    assert needle in r["body"]["detail"]
    assert client.get("/api/references").json() == []


def test_compare_needs_a_shared_cell_and_known_ids(client: TestClient, model_id: str) -> None:
    H = plant_response(FREQ)
    other = dtt_xml(FREQ, CMAP["zCorr"], {OUTS["xLvdt"]: H[0]})
    rid = _upload(client, other)["body"]["id"]
    r = client.get(f"/api/models/{model_id}/compare", params={"reference": rid})
    assert r.status_code == 422
    assert "no cell" in r.json()["detail"]
    assert client.get(f"/api/models/{model_id}/compare?reference=nope").status_code == 404
    assert client.get(f"/api/models/nope/compare?reference={rid}").status_code == 404


def test_a_reference_of_another_suspension_is_refused_by_compare(
    client: TestClient, model_id: str
) -> None:
    H = plant_response(FREQ)
    ne = channel_map_from_pattern("NE")
    rid = _upload(client, dtt_xml(FREQ, ne["xCorr"], {ne["xLvdt"]: H[0]}), suspension="NE")
    assert rid["status"] == 201, rid
    r = client.get(f"/api/models/{model_id}/compare", params={"reference": rid["body"]["id"]})
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert "suspension NE" in detail
    assert "suspension WE" in detail


def test_a_file_of_another_suspensions_channels_is_refused_at_upload(
    client: TestClient, settings: Settings
) -> None:
    H = plant_response(FREQ)
    ne = channel_map_from_pattern("NE")
    r = _upload(client, dtt_xml(FREQ, ne["xCorr"], {ne["xLvdt"]: H[0]}), suspension="WE")
    assert r["status"] == 422
    detail = r["body"]["detail"]
    assert ne["xCorr"] in detail
    assert "suspension WE" in detail
    assert client.get("/api/references").json() == []
    assert not list((settings.data_dir / "references").iterdir())


def test_channels_outside_the_map_and_missing_cells_are_flagged(
    client: TestClient, model_id: str
) -> None:
    H = plant_response(FREQ)
    odd = "V1:Sa_WE_F7_SPARE_500Hz"
    rid = _upload(client, dtt_xml(FREQ, EXC, {OUTS["xLvdt"]: H[0], odd: H[1]}))
    assert rid["body"]["unmapped_channels"] == [odd]
    r = client.get(f"/api/models/{model_id}/compare", params={"reference": rid["body"]["id"]})
    assert r.status_code == 200, r.json()
    body = r.json()
    assert [(c["output"], c["input"]) for c in body["cells"]] == [("xLvdt", "xCorr")]
    assert any(odd in w and "not channels of suspension WE" in w for w in body["warnings"])
    assert any(f"{odd}/xCorr" in w for w in body["warnings"])


def test_a_model_without_suspension_is_compared_with_a_warning(client: TestClient) -> None:
    doc = model_document()
    doc.pop("suspension")
    r = client.post("/api/models", json=doc)
    assert r.status_code == 201, r.text
    H = plant_response(FREQ)
    rid = _upload(client, dtt_xml(FREQ, EXC, {OUTS["xLvdt"]: H[0]}))["body"]["id"]
    body = client.get(f"/api/models/{r.json()['id']}/compare", params={"reference": rid}).json()
    assert body["cells"]
    assert body["cells"][0]["magnitude_error_db"] < 1e-5
    assert body["warnings"] == [
        "the model names no suspension: not checked against the reference's WE"
    ]
