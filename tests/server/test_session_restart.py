"""``restart`` in the replay state machine: from zero, playing, a new pass (issue 15)."""

from __future__ import annotations

import time
from typing import Any

import pytest
from fastapi.testclient import TestClient
from srv_helpers import model_document, simulate_plant

from server.app import create_app
from server.services.clock import FakeClock
from server.services.errors import ConflictError
from server.services.session_state import Action, SessionState, next_state
from server.settings import Settings


def _wait(c: TestClient, sid: str, state: str, timeout_s: float = 30.0) -> dict[str, Any]:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        st: dict[str, Any] = c.get(f"/api/sessions/{sid}").json()
        if st["state"] == state:
            return st
        time.sleep(0.02)
    raise AssertionError(f"session {sid} never became {state}")


def test_the_table_restarts_a_replay_from_where_it_can_play() -> None:
    for s in (SessionState.PLAYING, SessionState.PAUSED, SessionState.FINISHED):
        assert next_state(s, Action.RESTART) is SessionState.PLAYING
    for s in (SessionState.FAILED, SessionState.LIVE, SessionState.STARTING):
        with pytest.raises(ConflictError, match="cannot restart"):
            next_state(s, Action.RESTART)


def test_restart_plays_again_from_zero(settings: Settings, clock: FakeClock) -> None:
    s = settings.model_copy(update={"tick_s": 1.0, "block_s": 1.0})
    with TestClient(create_app(s, clock=clock)) as c:
        hub = c.app.state.hub  # type: ignore[attr-defined]
        rec = hub.recordings.add_arrays(
            suspension="WE", sample_rate_hz=10.0, data=simulate_plant(300.0, seed=2), name="t"
        )["id"]
        mid = c.post("/api/models", json=model_document()).json()["id"]
        sid = c.post("/api/sessions", json={"recording": rec, "models": [mid], "speed": 0})
        sid = sid.json()["id"]
        ctl = f"/api/sessions/{sid}/control"
        _wait(c, sid, "finished")
        # paused far in, then restarted: playing again, from zero
        c.post(ctl, json={"action": "speed", "speed": 1})
        c.post(ctl, json={"action": "seek", "position_s": 250})
        st = c.post(ctl, json={"action": "restart"})
        assert st.status_code == 200, st.text
        assert st.json()["state"] == "playing"
        assert st.json()["position_s"] == pytest.approx(0.0, abs=1.0)
        # it plays (on the fake clock) to the end again
        st2 = _wait(c, sid, "finished")
        assert st2["position_s"] == pytest.approx(300.0)
        again = c.post(ctl, json={"action": "restart"}).json()
        assert again["state"] == "playing"
        assert again["position_s"] < 10.0


def test_a_live_session_cannot_be_restarted(client: TestClient) -> None:
    client.post("/api/models", json=model_document())  # a live session needs a model
    signals = {s: [0.0] * 10 for s in ("xCorr", "xLvdt", "zLvdt")}
    with client.websocket_connect("/ws/ingest/WE") as ws:
        ws.send_json({"t0": 1.7e9, "sample_rate_hz": 10, "signals": signals})
        t0 = time.monotonic()
        while client.get("/api/sessions/live-WE").status_code != 200:
            assert time.monotonic() - t0 < 10
            time.sleep(0.05)
    r = client.post("/api/sessions/live-WE/control", json={"action": "restart"})
    assert r.status_code == 409
    assert "live session" in r.json()["detail"]
