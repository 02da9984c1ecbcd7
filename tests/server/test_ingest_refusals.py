"""``WS /ws/ingest/{suspension}``: a bad suspension name and a suspension without a model."""

from __future__ import annotations

import json
import logging
from typing import Any

import pytest
from fastapi.testclient import TestClient
from srv_helpers import model_document, simulate_plant
from starlette.websockets import WebSocketDisconnect


def _frame(data: dict[str, Any], k: int, n: int, fs: float = 10.0) -> str:
    return json.dumps(
        {
            "t0": 1.7e9 + k / fs,
            "sample_rate_hz": fs,
            "signals": {s: v[k : k + n].tolist() for s, v in data.items()},
        }
    )


@pytest.mark.parametrize(
    "name", ["W.E", "W%20E", "%2E%2E", "W%2E%2E%5Cx", "x" * 200, "-WE", "W%C3%A9" * 30]
)
def test_a_suspension_name_with_path_or_odd_characters_is_refused_and_nothing_made(
    client: TestClient, name: str
) -> None:
    client.post("/api/models", json=model_document())
    hub = client.app.state.hub  # type: ignore[attr-defined]
    before = set(hub.sessions.sessions)
    with client.websocket_connect(f"/ws/ingest/{name}") as ws:
        ans = json.loads(ws.receive_text())
        assert ans["ok"] is False
        assert "is not a suspension name" in ans["detail"]
        assert "letters, digits" in ans["detail"]
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_text()
    assert closed.value.code == 1008  # policy violation: the name, not a frame, is wrong
    assert "not a suspension name" in closed.value.reason
    assert set(hub.sessions.sessions) == before  # no live session
    fleet = client.get("/api/fleet").json()
    assert [m["suspension"] for m in fleet["members"]] == ["WE"]  # the model's, no other
    assert not list((hub.settings.data_dir).rglob("*live-*"))  # nothing stored under it


def test_a_good_name_still_streams(client: TestClient) -> None:
    client.post("/api/models", json=model_document(suspension="W_E-2"))
    data = simulate_plant(5.0, seed=1)
    with client.websocket_connect("/ws/ingest/W_E-2") as ws:
        ws.send_text(_frame(data, 0, 20))
        assert json.loads(ws.receive_text())["ok"] is True


def test_a_suspension_without_a_stored_model_is_told_what_to_do_on_every_frame(
    client: TestClient, caplog: pytest.LogCaptureFixture
) -> None:
    hub = client.app.state.hub  # type: ignore[attr-defined]
    data = simulate_plant(10.0, seed=2)
    with caplog.at_level(logging.DEBUG), client.websocket_connect("/ws/ingest/NE") as ws:
        answers = []
        for k in range(0, 100, 10):
            ws.send_text(_frame(data, k, 10))
            answers.append(json.loads(ws.receive_text()))
    assert all(a["ok"] is False for a in answers)
    details = {a["detail"] for a in answers}
    assert len(details) == 1  # the same sentence each time
    detail = details.pop()
    assert "no model of suspension 'NE'" in detail
    assert "upload" in detail
    assert "same length" not in detail
    assert "live-NE" not in hub.sessions.sessions  # no session that takes nothing
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]


def test_a_model_of_the_suspension_reading_other_signals_is_named(client: TestClient) -> None:
    client.post("/api/models", json=model_document(suspension="NE"))
    data = simulate_plant(3.0, seed=2)
    renamed = {f"{s}_v2": v for s, v in data.items()}
    with client.websocket_connect("/ws/ingest/NE") as ws:
        ws.send_text(_frame(renamed, 0, 10))
        ans = json.loads(ws.receive_text())
        ws.send_text(_frame(data, 0, 10, fs=20.0))
        rate = json.loads(ws.receive_text())
    assert ans["ok"] is False
    assert "reads xCorr, xLvdt, zLvdt" in ans["detail"]
    assert "the frames carry xCorr_v2, xLvdt_v2, zLvdt_v2" in ans["detail"]
    assert "name the signals" in ans["detail"]
    assert rate["ok"] is False
    assert "run at 10 Hz, the frames at 20 Hz" in rate["detail"]
