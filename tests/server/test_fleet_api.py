"""``GET /api/fleet``: one entry per suspension, data age on the server clock, bad names."""

from __future__ import annotations

import json
import time
from typing import Any

import pytest
from fastapi.testclient import TestClient
from srv_helpers import model_document, simulate_plant

from server.services.clock import FakeClock
from server.services.fleet import check_suspension_name

FS = 10.0


def _ingest(client: TestClient, suspension: str, seconds: float, seed: int) -> None:
    data = simulate_plant(seconds, seed=seed)
    n = round(seconds * FS)
    with client.websocket_connect(f"/ws/ingest/{suspension}") as ws:
        for k in range(0, n, 100):
            frame = {
                "t0": 1.7e9 + k / FS,
                "sample_rate_hz": FS,
                "signals": {s: v[k : k + 100].tolist() for s, v in data.items()},
            }
            ws.send_text(json.dumps(frame))
            ack = json.loads(ws.receive_text())
            assert ack["ok"], ack


def _member(client: TestClient, name: str, **params: Any) -> dict[str, Any]:
    body = client.get("/api/fleet", params=params).json()
    by = {m["suspension"]: m for m in body["members"]}
    assert name in by, sorted(by)
    return by[name]


def test_two_live_suspensions_each_with_its_models_modes_and_data_age(
    client: TestClient, clock: FakeClock
) -> None:
    we = client.post("/api/models", json=model_document(suspension="WE")).json()["id"]
    wi = client.post("/api/models", json=model_document(suspension="WI", name="wi")).json()["id"]
    _ingest(client, "WE", 300.0, seed=3)
    _ingest(client, "WI", 300.0, seed=4)
    body = client.get("/api/fleet").json()
    assert body["stale_after_s"] == 300.0
    assert [m["suspension"] for m in body["members"]] == ["WE", "WI"]
    for m, mid in zip(body["members"], (we, wi), strict=True):
        assert [x["id"] for x in m["models"]] == [mid]
        assert m["primary_session"] == f"live-{m['suspension']}"
        assert [s["kind"] for s in m["sessions"]] == ["live"]
        assert m["sessions"][0]["position_s"] == pytest.approx(300.0)
        # the fake clock did not move since the last frame: the data is fresh
        assert m["data_age_s"] == pytest.approx(0.0)
        assert m["stale"] is False
        assert m["status"] in ("ok", "drifting", "alarm")
        # both modes of the model, each in one of the tile's states
        assert sorted(x["index"] for x in m["modes"]) == [0, 1]
        assert {x["model"] for x in m["modes"]} == {mid}
        assert sum(m["mode_counts"].values()) == 2
        assert m["observer_health"] in ("ok", "poor")
        assert [o["model"] for o in m["observers"]] == [mid]
        assert set(m["alarms"]) == {"MAJOR", "MINOR", "INVALID", "unacknowledged"}
    # the one entry answers like the list's
    one = client.get("/api/fleet/WI").json()
    assert one["suspension"] == "WI"
    assert one["models"][0]["id"] == wi


def test_a_member_whose_data_stopped_an_hour_ago_is_stale(
    client: TestClient, clock: FakeClock
) -> None:
    for name in ("WE", "WI"):
        client.post("/api/models", json=model_document(suspension=name))
    _ingest(client, "WE", 60.0, seed=3)
    _ingest(client, "WI", 60.0, seed=4)
    clock.advance(3600.0)
    _ingest(client, "WE", 30.0, seed=5)  # WE goes on; WI stopped an hour ago
    we, wi = _member(client, "WE"), _member(client, "WI")
    assert we["stale"] is False
    assert we["data_age_s"] == pytest.approx(0.0)
    assert wi["stale"] is True
    assert wi["status"] == "stale"
    assert wi["data_age_s"] == pytest.approx(3600.0)
    assert wi["status_text"] == "stale: no data for 60 min (more than 5 min)"
    # the threshold is the caller's: two hours and the member is fresh again
    assert _member(client, "WI", stale_after_s=7200)["stale"] is False


def test_replays_count_wall_time_since_they_last_processed_a_sample(
    client: TestClient, clock: FakeClock
) -> None:
    hub = client.app.state.hub  # type: ignore[attr-defined]
    rec = hub.recordings.add_arrays(
        suspension="WI", sample_rate_hz=FS, data=simulate_plant(120.0, seed=2), name="t"
    )["id"]
    mid = client.post("/api/models", json=model_document(suspension="WI")).json()["id"]
    sid = client.post("/api/sessions", json={"recording": rec, "models": [mid], "speed": 0})
    sid = sid.json()["id"]
    t0 = time.monotonic()
    while client.get(f"/api/sessions/{sid}").json()["state"] != "finished":
        assert time.monotonic() - t0 < 30, "the replay did not finish"
        time.sleep(0.02)
    m = _member(client, "WI")
    assert m["primary_session"] == sid
    assert m["recordings"] == 1
    assert m["sessions"][0]["kind"] == "replay"
    assert m["data_age_s"] is not None
    age = m["data_age_s"]
    clock.advance(900.0)  # finished: no new sample, the age grows with the clock
    m = _member(client, "WI")
    assert m["data_age_s"] == pytest.approx(age + 900.0)
    assert m["stale"] is True


def test_a_suspension_known_only_by_a_model_has_no_data(client: TestClient) -> None:
    client.post("/api/models", json=model_document(suspension="WE"))
    m = _member(client, "WE")
    assert m["status"] == "no_data"
    assert m["status_text"] == "no running session"
    assert m["primary_session"] is None
    assert m["data_age_s"] is None
    assert m["stale"] is False
    assert m["observer_health"] == "unknown"
    assert client.get("/api/fleet").json()["members"][0]["sessions"] == []


@pytest.mark.parametrize(
    "name",
    ["..%2F..%2Fetc", "W%2FE", "W%5CE", "%2E%2E", "W..E", "WE.json", "a" * 40, "W%20E", "%00"],
)
def test_a_suspension_name_with_path_characters_is_a_clear_422(
    client: TestClient, name: str
) -> None:
    r = client.get(f"/api/fleet/{name}")
    assert r.status_code == 422, r.text
    assert "is not a suspension name" in r.json()["detail"]
    assert "letters, digits, - or _" in r.json()["detail"]


def test_an_unknown_suspension_is_404_and_a_bad_threshold_422(client: TestClient) -> None:
    r = client.get("/api/fleet/WX")
    assert r.status_code == 404
    assert "no suspension 'WX'" in r.json()["detail"]
    assert client.get("/api/fleet", params={"stale_after_s": 0}).status_code == 422
    assert client.get("/api/fleet", params={"stale_after_s": "soon"}).status_code == 422


def test_the_name_check_accepts_the_paper_names_and_refuses_path_characters() -> None:
    for ok in ("WE", "WI", "NE", "SR-2", "bs_1"):
        assert check_suspension_name(ok) == ok
    for bad in ("", "W/E", "../WE", "W\\E", ".WE", "-WE", "W E", "WÉ"):
        with pytest.raises(ValueError, match="is not a suspension name"):
            check_suspension_name(bad)
