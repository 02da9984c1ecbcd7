"""Replay sessions in-process: speed 0 and real time on a fake clock, control, streams."""

from __future__ import annotations

import json
import time
from typing import Any

import pytest
from fastapi.testclient import TestClient
from srv_helpers import model_document, simulate_plant
from starlette.websockets import WebSocketDisconnect

from server.app import create_app
from server.messages import message_adapter
from server.services.clock import FakeClock
from server.settings import Settings


def _setup(client: TestClient, duration_s: float = 600.0) -> tuple[str, str]:
    hub = client.app.state.hub  # type: ignore[attr-defined]
    rec = hub.recordings.add_arrays(
        suspension="WE", sample_rate_hz=10.0, data=simulate_plant(duration_s, seed=2), name="t"
    )
    mid = client.post("/api/models", json=model_document()).json()["id"]
    return rec["id"], mid


def _wait(client: TestClient, sid: str, state: str, timeout_s: float = 30.0) -> dict[str, Any]:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        st = client.get(f"/api/sessions/{sid}").json()
        if st["state"] == state:
            return st
        time.sleep(0.02)
    raise AssertionError(f"session {sid} never became {state}: {st}")


def test_replay_as_fast_as_possible(client: TestClient) -> None:
    rec, mid = _setup(client)
    assert client.get("/api/recordings").json()[0]["id"] == rec
    r = client.post("/api/sessions", json={"recording": rec, "models": [mid], "speed": 0})
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    st = _wait(client, sid, "finished")
    assert st["position_s"] == pytest.approx(600.0)
    assert st["duration_s"] == pytest.approx(600.0)
    tr = client.get(f"/api/sessions/{sid}/trends", params={"resolution": "1m"}).json()
    f = tr["series"][f"{mid}/0/frequency_hz"]
    assert len(f) >= 5
    assert all(0.45 < p["mean"] < 0.55 for p in f)  # the model's 0.5 Hz mode, tracked
    assert f"{mid}/1/amplitude" in tr["series"]
    one = client.get(
        f"/api/sessions/{sid}/trends",
        params={"resolution": "1s", "series": f"{mid}/nis", "max_points": 7},
    ).json()
    assert list(one["series"]) == [f"{mid}/nis"]
    assert len(one["series"][f"{mid}/nis"]) == 7
    assert isinstance(client.get(f"/api/sessions/{sid}/alarms").json(), list)
    assert client.delete(f"/api/sessions/{sid}").status_code == 204
    assert client.get(f"/api/sessions/{sid}").status_code == 404


def test_real_time_on_a_fake_clock_replays_ten_minutes_quickly(
    settings: Settings, clock: FakeClock
) -> None:
    s = settings.model_copy(update={"tick_s": 1.0, "block_s": 1.0})
    with TestClient(create_app(s, clock=clock)) as c:
        rec, mid = _setup(c)
        sid = c.post("/api/sessions", json={"recording": rec, "models": [mid], "speed": 1}).json()[
            "id"
        ]
        st = _wait(c, sid, "finished")
        assert st["position_s"] == pytest.approx(600.0)
        assert clock.now() == pytest.approx(600.0, abs=3.0)  # session time followed the clock


def test_control_state_machine(settings: Settings, clock: FakeClock) -> None:
    s = settings.model_copy(update={"tick_s": 1.0, "block_s": 1.0})
    with TestClient(create_app(s, clock=clock)) as c:
        rec, mid = _setup(c)
        body = {"recording": rec, "models": [mid], "speed": 1}
        sid = c.post("/api/sessions", json=body).json()["id"]
        ctl = f"/api/sessions/{sid}/control"
        st = c.post(ctl, json={"action": "pause"}).json()
        assert st["state"] == "paused"
        pos = st["position_s"]
        time.sleep(0.05)
        assert c.get(f"/api/sessions/{sid}").json()["position_s"] == pos
        st = c.post(ctl, json={"action": "seek", "position_s": 500}).json()
        assert st["position_s"] == pytest.approx(500)
        assert st["state"] == "paused"
        assert c.post(ctl, json={"action": "seek", "position_s": 9999}).status_code == 422
        assert c.post(ctl, json={"action": "seek"}).status_code == 422
        assert c.post(ctl, json={"action": "jump"}).status_code == 422
        st = c.post(ctl, json={"action": "speed", "speed": 0}).json()
        assert st["speed"] == 0
        c.post(ctl, json={"action": "play"})
        _wait(c, sid, "finished")
        st = c.post(ctl, json={"action": "seek", "position_s": 100}).json()
        assert st["state"] == "paused"
        assert c.post("/api/sessions/nope/control", json={"action": "play"}).status_code == 404


def test_websocket_frames_are_numbered_and_typed(client: TestClient) -> None:
    rec, mid = _setup(client)
    body = {"recording": rec, "models": [mid], "speed": 0}
    sid = client.post("/api/sessions", json=body).json()["id"]
    with client.websocket_connect(f"/ws/sessions/{sid}") as ws:
        frames = [message_adapter.validate_json(ws.receive_text()) for _ in range(4)]
    types = {f.type for f in frames}
    assert {"status", "hsv", "bode"} <= types
    hsv = next(f for f in frames if f.type == "hsv")
    assert len(hsv.values) == 4
    bode = next(f for f in frames if f.type == "bode")
    assert len(bode.model_response.re) == 2  # outputs
    assert len(bode.model_response.re[0]) == 1  # inputs
    assert len(bode.modal_response.re) == 4  # modal states
    st = _wait(client, sid, "finished")
    assert st["clients"] == 0


def test_bad_session_requests(client: TestClient) -> None:
    rec, mid = _setup(client, 120.0)
    bad = [
        ({"recording": "nope", "models": [mid]}, 404),
        ({"recording": rec, "models": ["nope"]}, 404),
        ({"recording": rec, "models": [mid], "speed": -1}, 422),
        ({"recording": rec}, 201),
        ({"models": [mid]}, 422),
    ]
    for body, status in bad:
        r = client.post("/api/sessions", json=body)
        assert r.status_code == status, (body, r.text)
        assert "detail" in r.json() or status == 201
    r = client.post("/api/sessions", content=b"{", headers={"content-type": "application/json"})
    assert r.status_code == 400
    assert "JSON" in r.json()["detail"]
    with (
        client.websocket_connect("/ws/sessions/nope") as ws,
        pytest.raises(WebSocketDisconnect) as info,
    ):
        ws.receive_text()
    assert info.value.code == 4404


def test_session_limit(settings: Settings, clock: FakeClock) -> None:
    s = settings.model_copy(update={"max_sessions": 1})
    with TestClient(create_app(s, clock=clock)) as c:
        rec, mid = _setup(c, 60.0)
        body = {"recording": rec, "models": [mid], "speed": 1}
        assert c.post("/api/sessions", json=body).status_code == 201
        r = c.post("/api/sessions", json=body)
        assert r.status_code == 409
        assert "MODESCOPE_MAX_SESSIONS" in r.json()["detail"]


def test_ingest_feeds_a_live_session(client: TestClient) -> None:
    _, mid = _setup(client, 60.0)
    data = simulate_plant(200.0, seed=5)
    with client.websocket_connect("/ws/ingest/WE") as ws:
        for k in range(0, 2000, 100):
            frame = {
                "t0": 1.7e9 + k / 10,
                "sample_rate_hz": 10.0,
                "signals": {n: v[k : k + 100].tolist() for n, v in data.items()},
            }
            ws.send_text(json.dumps(frame))
            ack = json.loads(ws.receive_text())
            assert ack["ok"], ack
        ws.send_text("not json")
        assert json.loads(ws.receive_text())["ok"] is False
        ws.send_text(json.dumps({"sample_rate_hz": 10, "signals": {"xLvdt": [1, 2], "zLvdt": [1]}}))
        assert "same number" in json.loads(ws.receive_text())["detail"]
    st = client.get("/api/sessions/live-WE").json()
    assert st["kind"] == "live"
    assert st["suspension"] == "WE"
    assert st["models"] == [mid]
    assert st["position_s"] == pytest.approx(200.0)
    r = client.post("/api/sessions/live-WE/control", json={"action": "pause"})
    assert r.status_code == 409


def test_session_states_move_only_through_the_table() -> None:
    from server.services.errors import ConflictError
    from server.services.session_state import TRANSITIONS, Action, SessionState, next_state
    from server.services.sessions import Session

    S, A = SessionState, Action
    # the changes the driver once made past the table are rows of it now
    assert next_state(S.STARTING, A.PLAY) is S.PLAYING  # opened and playing
    assert next_state(S.FINISHED, A.SEEK) is S.PAUSED  # sought back after the end
    assert next_state(S.PLAYING, A.SEEK) is S.PLAYING
    assert all(next_state(s, A.FAIL) is S.FAILED for s in S)  # a failure from anywhere
    assert next_state(S.PLAYING, A.END) is S.FINISHED
    with pytest.raises(ConflictError, match="cannot play a session that is failed"):
        next_state(S.FAILED, A.PLAY)
    with pytest.raises(ConflictError, match="cannot end a session that is paused"):
        next_state(S.PAUSED, A.END)
    assert {a for _, a in TRANSITIONS} == set(A)
    assert not any(s is S.LIVE for s in TRANSITIONS.values())  # a live session is born so
    # and nothing assigns the state from outside
    assert isinstance(Session.state, property)
    assert Session.state.fset is None
