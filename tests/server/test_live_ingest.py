"""Live ingest: frames gathered into whole blocks, the live status frame, start-up phases."""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from pydantic import BaseModel
from srv_helpers import model_document, simulate_plant

from server.messages import StartupProgress, StatusMessage, message_adapter
from server.services import sessions as sessions_module
from server.services.errors import InvalidInputError
from server.services.live import LiveBuffer, live_models
from server.services.startup import StartupFacts, startup_progress


def test_live_buffer_hands_out_whole_blocks_and_keeps_the_rest() -> None:
    buf = LiveBuffer(["a", "b"], block_n=10)
    a, b = np.arange(27.0), -np.arange(27.0)
    out = [buf.add({"a": a[k : k + 4].tolist(), "b": b[k : k + 4].tolist()}) for k in (0, 4)]
    assert out == [None, None]
    assert buf.pending_n == 8
    blocks = buf.add({"b": b[8:27].tolist(), "a": a[8:27].tolist(), "extra": [0.0]})
    assert blocks is not None
    assert blocks.shape == (2, 20)  # two whole blocks, the signals in the buffer's order
    np.testing.assert_array_equal(blocks[0], a[:20])
    np.testing.assert_array_equal(blocks[1], b[:20])
    assert buf.pending_n == 7
    rest = buf.add({"a": a[:3].tolist(), "b": b[:3].tolist()})
    assert rest is not None
    np.testing.assert_array_equal(rest[0], np.r_[a[20:27], a[:3]])


@pytest.mark.parametrize(
    ("frame", "match"),
    [
        ({"a": [1.0]}, "lacks the signals b"),
        ({"a": [1.0, 2.0], "b": [1.0]}, "same length"),
        ({"a": [[1.0]], "b": [[1.0]]}, "same length"),
        ({"a": ["x"], "b": [1.0]}, "not a list of numbers"),
    ],
)
def test_live_buffer_refuses_a_bad_frame_with_a_sentence(frame: dict[str, Any], match: str) -> None:
    buf = LiveBuffer(["a", "b"], block_n=4)
    with pytest.raises(InvalidInputError, match=match):
        buf.add(frame)
    assert buf.pending_n == 0  # nothing of a refused frame is kept


def _summary(mid: str, suspension: str = "WE", fs: float = 10.0) -> dict[str, Any]:
    return {
        "id": mid,
        "suspension": suspension,
        "inputs": ["xCorr"],
        "outputs": ["xLvdt", "zLvdt"],
        "sample_rate_hz": fs,
    }


def test_live_models_keeps_the_suspensions_models_that_fit_the_frames() -> None:
    stored = [
        _summary("a"),
        _summary("b", suspension="WI"),
        _summary("c", fs=50.0),
        {**_summary("d"), "outputs": ["xLvdt", "tyLvdt"]},
        _summary("e"),
    ]
    frames = ["xCorr", "xLvdt", "zLvdt", "tyAcc"]  # an extra signal is no reason to refuse
    assert live_models(stored, "WE", frames, 10.0) == ["a", "e"]
    assert live_models(stored, "WE", ["xCorr", "xLvdt", "zLvdt", "tyLvdt"], 10.0) == [
        "a",
        "d",
        "e",
    ]


@pytest.mark.parametrize(
    ("signals", "fs", "match"),
    [
        (["xCorr", "xLvdt", "zLvdt"], 10.0, "'NE' matches the ingest frames: none is stored"),
        (["xLvdt"], 10.0, "the frames carry xLvdt, but a reads xCorr, xLvdt, zLvdt; name"),
        (["xCorr", "xLvdt", "zLvdt"], 20.0, "run at 10 Hz, the frames at 20 Hz"),
    ],
)
def test_live_models_says_why_none_fits(signals: list[str], fs: float, match: str) -> None:
    sus = "NE" if "none is stored" in match else "WE"
    with pytest.raises(InvalidInputError, match=match):
        live_models([_summary("a"), _summary("b", suspension="WI")], sus, signals, fs)


def test_startup_progress_moves_through_its_phases_in_words() -> None:
    def p(phase: Any, filled: float = 0.0, shared: int = 0) -> StartupProgress:
        return startup_progress(StartupFacts(phase, 2, shared, filled, 120.0))

    assert p("worker").fraction == 0.0
    assert p("worker").detail == "starting its worker process"
    assert "shared with 3 other sessions" in p("worker", shared=3).detail
    assert p("observers").detail.startswith("building the observers of 2 models")
    w = [p("warmup", f) for f in (0.0, 60.0, 120.0, 500.0)]
    assert [x.fraction for x in w] == [0.2, 0.6, 1.0, 1.0]
    assert w[1].detail.startswith("warming up: 60 of the 120 s of data")
    assert p("running").fraction == 1.0


def _frames(ws: Any, n: int) -> list[dict[str, Any]]:
    return [json.loads(ws.receive_text()) for _ in range(n)]


def test_a_live_session_gathers_frames_into_blocks_and_names_its_suspension(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    sent: list[StatusMessage] = []

    class Recording(sessions_module.Publisher):
        def publish(self, msg: BaseModel) -> None:
            if isinstance(msg, StatusMessage):
                sent.append(msg)
            super().publish(msg)

    monkeypatch.setattr(sessions_module, "Publisher", Recording)
    mid = client.post("/api/models", json=model_document()).json()["id"]
    data = simulate_plant(30.0, seed=7)  # 10 Hz; blocks of 1 s = 10 samples
    hub = client.app.state.hub  # type: ignore[attr-defined]
    with client.websocket_connect("/ws/ingest/WE") as ws:

        def send(k: int, n: int) -> dict[str, Any]:
            frame = {
                "t0": 1.7e9 + k / 10,
                "sample_rate_hz": 10.0,
                "signals": {s: v[k : k + n].tolist() for s, v in data.items()},
            }
            ws.send_text(json.dumps(frame))
            ans: dict[str, Any] = json.loads(ws.receive_text())
            assert ans["ok"], ans
            return ans

        first = send(0, 3)
        sess = hub.sessions.get("live-WE")
        assert first["position_s"] == 0.0  # 3 samples wait for their block
        # frames of 3 samples (0.3 s): a block goes to the worker once 10 have come
        for k in range(3, 150, 3):
            send(k, 3)
        assert sess.position_s == pytest.approx(15.0)
        # the observer ran whole blocks: its health frames count 10 samples
        health = sess.dispatch.latest_health[mid]
        assert health.t == pytest.approx(15.0)
        with client.websocket_connect("/ws/sessions/live-WE") as watch:
            status = message_adapter.validate_python(_frames(watch, 1)[0])
    assert status.type == "status"
    assert status.suspension == "WE"  # was "" in the live status frame
    assert status.kind == "live"
    assert status.startup is not None
    assert status.startup.phase == "warmup"  # 15 s of the 120 s the first estimates need
    assert "15 of the 120 s" in status.startup.detail
    # every status frame names it, the first ones (sent before the worker has built the
    # pipeline and its info) too
    assert sent[0].startup is not None
    assert sent[0].startup.phase == "worker"
    assert {m.suspension for m in sent} == {"WE"}
    st = client.get("/api/sessions/live-WE").json()
    assert st["suspension"] == "WE"
    assert st["startup"]["phase"] == "warmup"


def test_a_replay_reports_its_start_up_phases_in_order(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: list[tuple[str, float]] = []

    class Recording(sessions_module.Publisher):
        def publish(self, msg: BaseModel) -> None:
            if isinstance(msg, StatusMessage) and msg.startup is not None:
                seen.append((msg.startup.phase, msg.startup.fraction))
            super().publish(msg)

    monkeypatch.setattr(sessions_module, "Publisher", Recording)
    hub = client.app.state.hub  # type: ignore[attr-defined]
    rec = hub.recordings.add_arrays(
        suspension="WE", sample_rate_hz=10.0, data=simulate_plant(400.0, seed=3), name="t"
    )["id"]
    mid = client.post("/api/models", json=model_document()).json()["id"]
    r = client.post("/api/sessions", json={"recording": rec, "models": [mid], "speed": 0})
    assert r.status_code == 201
    assert r.json()["startup"]["phase"] in ("warmup", "running")
    sid = r.json()["id"]
    t0 = time.monotonic()
    while client.get(f"/api/sessions/{sid}").json()["state"] != "finished":
        assert time.monotonic() - t0 < 60
        time.sleep(0.02)
    st = client.get(f"/api/sessions/{sid}").json()
    assert st["startup"] == {"phase": "running", "fraction": 1.0, "detail": "running"}
    phases = [p for k, (p, _) in enumerate(seen) if k == 0 or p != seen[k - 1][0]]
    assert phases == ["worker", "observers", "warmup", "running"]
    fractions = [f for _, f in seen]
    assert fractions == sorted(fractions)  # forward only
