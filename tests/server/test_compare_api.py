"""GET /api/compare: WE against WI as in the paper's figures, a model against itself,
channels that differ, and the refusals."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient
from lqg_plant import plant_model
from srv_helpers import model_document

from observer import model_to_document
from recordings.sim import Plant, superattenuator_plant

# Two members of the simulator's family, as the paper's WE and WI: their first two IP modes
# swap order (WE: IP-z 0.0390 Hz below IP-x 0.0433 Hz; WI: IP-x 0.0389 Hz below IP-z 0.0428 Hz)
WE, WI = superattenuator_plant(0), superattenuator_plant(1)


def _upload(client: TestClient, doc: dict) -> str:
    r = client.post("/api/models", json=doc)
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def _names(plant: Plant, modes: list[dict]) -> list[str]:
    """The plant's name of each of the model's modes (the nearest of its own frequencies)."""
    f = np.array([m.frequency_hz for m in plant.modes])
    return [plant.modes[int(np.argmin(abs(f - md["frequency_hz"])))].name for md in modes]


@pytest.fixture
def we_wi(client: TestClient) -> tuple[str, str]:
    a = _upload(client, model_to_document(plant_model(WE), suspension="WE"))
    b = _upload(client, model_to_document(plant_model(WI), suspension="WI"))
    return a, b


def test_we_and_wi_match_mode_by_mode_by_their_shapes(
    client: TestClient, we_wi: tuple[str, str]
) -> None:
    a, b = we_wi
    r = client.get("/api/compare", params={"a": a, "b": b})
    assert r.status_code == 200, r.text
    body = r.json()
    ma, mb = body["a"]["modes"], body["b"]["modes"]
    assert len(ma) == len(mb) == 15
    assert body["unmatched_a"] == body["unmatched_b"] == []
    na, nb = _names(WE, ma), _names(WI, mb)
    assert na[:2] == ["IP-z", "IP-x"]
    assert nb[:2] == ["IP-x", "IP-z"]
    # every pair joins the same mode of the two suspensions: IP-x with IP-x across the swap
    assert [(na[p["a"]], nb[p["b"]]) for p in body["pairs"]] == [(n, n) for n in na]
    by_name = {na[p["a"]]: p for p in body["pairs"]}
    for name in ("IP-x", "IP-z", "IP-ty"):
        p = by_name[name]
        assert p["mac"] > 0.9
        fa = next(m.frequency_hz for m in WE.modes if m.name == name)
        fb = next(m.frequency_hz for m in WI.modes if m.name == name)
        assert p["frequency_difference_hz"] == pytest.approx(fb - fa, rel=1e-6, abs=1e-9)
        assert p["frequency_difference_percent"] == pytest.approx(100 * (fb - fa) / fa, rel=1e-4)
    # Fig. 4 and Fig. 3 / Fig. 6 are the models' own figures on one grid
    for side, mid in (("a", a), ("b", b)):
        own = client.get(f"/api/models/{mid}").json()["summary"]
        assert body[side]["hankel_singular_values"] == own["hankel_singular_values"]
        resp = client.get(f"/api/models/{mid}/response", params={"n": 120}).json()
        assert body["freq_hz"] == resp["freq_hz"]
        assert body[side]["response"] == resp["response"]
        assert body[side]["modal_response"] == resp["modal_response"]
        assert np.asarray(body[side]["modal_response"]["re"]).shape == (30, 3, 120)
    assert body["common_inputs"] == ["xCorr", "zCorr", "tyCorr"]
    assert body["common_outputs"] == ["xLvdt", "zLvdt", "tyLvdt"]
    assert body["differences"] == []


def test_a_model_compared_with_itself_matches_every_mode(client: TestClient) -> None:
    a = _upload(client, model_document())
    body = client.get("/api/compare", params={"a": a, "b": a}).json()
    assert [(p["a"], p["b"]) for p in body["pairs"]] == [(0, 0), (1, 1)]
    assert all(p["mac"] == pytest.approx(1.0, abs=1e-9) for p in body["pairs"])
    assert all(p["frequency_difference_hz"] == 0.0 for p in body["pairs"])
    assert body["unmatched_a"] == body["unmatched_b"] == []
    assert body["differences"] == []


def test_models_of_other_channels_compare_on_the_shared_ones(client: TestClient) -> None:
    a = _upload(client, model_document())  # xCorr -> xLvdt, zLvdt
    b = _upload(client, model_document(outputs=["tyLvdt", "xLvdt"], sample_rate_hz=20.0))
    body = client.get("/api/compare", params={"a": a, "b": b, "n": 50}).json()
    assert body["common_inputs"] == ["xCorr"]
    assert body["common_outputs"] == ["xLvdt"]
    text = " ".join(body["differences"])
    assert f"only {a} has zLvdt, only {b} has tyLvdt" in text
    assert "sample rates differ (10 Hz and 20 Hz)" in text
    assert np.asarray(body["a"]["response"]["re"]).shape == (1, 1, 50)
    assert np.asarray(body["b"]["response"]["re"]).shape == (1, 1, 50)
    assert max(body["freq_hz"]) == pytest.approx(4.5)  # 0.45 x the lower rate
    # b's xLvdt is its second output: the shapes were compared on the right entry
    a_resp = client.get(f"/api/models/{a}/response", params={"n": 50}).json()
    assert body["a"]["response"]["re"][0][0] == a_resp["response"]["re"][0][0]


def test_refusals_name_the_culprit(client: TestClient) -> None:
    a = _upload(client, model_document())
    r = client.get("/api/compare", params={"a": a, "b": "nosuchmodel"})
    assert r.status_code == 404
    assert "nosuchmodel" in r.json()["detail"]
    r = client.get("/api/compare", params={"a": "../models/x", "b": a})
    assert r.status_code == 404
    assert "../models/x" in r.json()["detail"]
    c = _upload(client, model_document(inputs=["zCorr"]))
    r = client.get("/api/compare", params={"a": a, "b": c})
    assert r.status_code == 422
    assert r.json()["detail"] == (
        f"models {a} and {c} share no inputs: {a} has xCorr, {c} has zCorr; compare models "
        "of the same sensors and coils"
    )
    r = client.get("/api/compare", params={"a": a, "b": a, "max_cost": 0})
    assert r.status_code == 422
    assert "max_cost" in r.json()["detail"]
    r = client.get("/api/compare", params={"a": a, "b": a, "n": 1})
    assert r.status_code == 422
    assert "n is 1" in r.json()["detail"]
    assert client.get("/api/compare", params={"a": a}).status_code == 422
