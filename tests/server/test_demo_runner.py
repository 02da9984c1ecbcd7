"""The demo's first-start replay: as fast as it goes until the first alarm, then demo speed."""

from __future__ import annotations

import asyncio
from types import SimpleNamespace
from typing import Any

from srv_helpers import run_async

from server.services.demo import DEMO_STEP_START_S, DemoRunner


class _FakeSession:
    def __init__(self, fire_after: int | None, advance_s: float = 10.0) -> None:
        self.state = "playing"
        self.position_s = 0.0
        self.ticks = 0
        self.fire_after = fire_after
        self.advance_s = advance_s
        self.speeds: list[float] = []

    @property
    def alarms(self) -> Any:
        self.ticks += 1
        self.position_s += self.advance_s
        fired = self.fire_after is not None and self.ticks >= self.fire_after
        return SimpleNamespace(list=lambda: [SimpleNamespace(state="firing")] if fired else [])

    async def control(self, action: str, *, speed: float) -> None:
        assert action == "speed"
        self.speeds.append(speed)


def _runner(tmp: Any) -> DemoRunner:
    settings: Any = SimpleNamespace(demo_speed=120.0, data_dir=tmp)
    none: Any = None
    return DemoRunner(settings=settings, sessions=none, recordings=none, models=none)


def test_speed_drops_to_demo_speed_once_an_alarm_fired(tmp_path: Any) -> None:
    sess = _FakeSession(fire_after=3)
    # in a thread of its own: a browser test's Playwright may hold this thread's loop
    run_async(lambda: asyncio.wait_for(_runner(tmp_path)._slow_down(sess), 5.0))
    assert sess.speeds == [120.0]
    assert sess.ticks == 3


def test_speed_drops_without_an_alarm_an_hour_after_the_step(tmp_path: Any) -> None:
    sess = _FakeSession(fire_after=None, advance_s=1000.0)
    # in a thread of its own: a browser test's Playwright may hold this thread's loop
    run_async(lambda: asyncio.wait_for(_runner(tmp_path)._slow_down(sess), 5.0))
    assert sess.speeds == [120.0]
    assert sess.position_s >= DEMO_STEP_START_S + 3600.0


def test_a_failed_session_is_left_alone(tmp_path: Any) -> None:
    sess = _FakeSession(fire_after=1)
    sess.state = "failed"
    # in a thread of its own: a browser test's Playwright may hold this thread's loop
    run_async(lambda: asyncio.wait_for(_runner(tmp_path)._slow_down(sess), 5.0))
    assert sess.speeds == []


class _FakeSessions:
    def __init__(self) -> None:
        self.calls: list[tuple[str, list[str], float, str]] = []

    async def create_replay(
        self, recording: str, models: list[str], *, speed: float, loop: bool, sid: str
    ) -> Any:
        assert loop
        self.calls.append((recording, models, speed, sid))
        return SimpleNamespace(id=sid)


def _two_member_runner(tmp: Any, *, wi_ready: bool) -> tuple[DemoRunner, _FakeSessions]:
    import json

    from server.services.demo import DEMO_MEMBERS

    root = tmp / "demo"
    root.mkdir()
    for m in DEMO_MEMBERS if wi_ready else DEMO_MEMBERS[:1]:
        info = {"ambient_id": f"{m.prefix}ambient", "model_id": f"model-{m.suspension}"}
        (root / m.ready).write_text(json.dumps(info))
    settings: Any = SimpleNamespace(demo_speed=120.0, data_dir=tmp, demo_fast_start=False)
    sessions = _FakeSessions()
    none: Any = None
    runner = DemoRunner(settings=settings, sessions=sessions, recordings=none, models=none)  # type: ignore[arg-type]
    return runner, sessions


def test_the_demo_replays_both_suspensions_we_first(tmp_path: Any) -> None:
    runner, sessions = _two_member_runner(tmp_path, wi_ready=True)
    run_async(lambda: asyncio.wait_for(runner._run(), 5.0))
    assert sessions.calls == [
        ("demo-ambient", ["model-WE"], 120.0, "demo"),
        ("demo-WI-ambient", ["model-WI"], 120.0, "demo-WI"),
    ]
    assert runner.state["state"] == "running"
    assert runner.state["members"] == {"WE": "running", "WI": "running"}


def test_a_failed_second_suspension_leaves_the_first_running(tmp_path: Any) -> None:
    runner, sessions = _two_member_runner(tmp_path, wi_ready=False)

    async def broken(member: Any) -> dict[str, Any]:
        raise RuntimeError(f"no plant for {member.suspension}")

    runner._build = broken  # type: ignore[method-assign]
    run_async(lambda: asyncio.wait_for(runner._run(), 5.0))
    assert [c[3] for c in sessions.calls] == ["demo"]
    assert runner.state["state"] == "running"
    assert runner.state["members"]["WI"] == "failed: RuntimeError: no plant for WI"
