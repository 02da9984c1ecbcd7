"""The embedded demo: two suspensions' simulated recordings, identified models, replays.

The demo holds two suspensions of the paper, WE and WI: two plants of the simulator's
family (WE the nominal plant of seed 0, WI the member of seed 1 with the family's full
variation, its modes up to 15 % away). On a first start (no ``demo/ready.json`` under the
data dir) a background task writes WE's demo set with :func:`recordings.write_demo` (three
900 s excitations and a two-hour ambient session with an IP temperature drift of 4.4 K,
-3 % on IP-x, over 30 minutes from 900 s on, after the alarms' reference period: the
detection floor of ``bench/detection.py``; and a +1 % step of chain-x1 from 960 s to
2400 s, the first alarm), identifies one observer model from the three excitations
together with :func:`observer.n4sid` (in a worker process), and starts a looping replay
of the ambient session (session id ``demo``), as fast as it goes until the first alarm
has fired, then at ``demo_speed``. Only then is WI built the same way (its ambient
session drifts, with no step) into ``demo/ready-WI.json`` and replayed as session
``demo-WI`` at ``demo_speed``: the first look waits for one suspension, not two. Later
starts find the ready files and only start the replays. ``/api/health`` answers
throughout and reports ``demo.state``, ``demo.progress`` (WE's build) and
``demo.members`` (each suspension's phase).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..settings import Settings
from .identification import Identified, default_signals, identify_recordings
from .models import ModelStore, parse_document
from .recordings import RecordingStore
from .session_manager import SessionManager
from .storage import atomic_write_bytes
from .worker import run_in_subprocess

__all__ = ["DEMO_MEMBERS", "DEMO_SESSION", "DemoMember", "DemoRunner"]

log = logging.getLogger("modescope.demo")

DEMO_SESSION = "demo"
DEMO_STEP_MODE = 7  # the plant's chain-x1
DEMO_STEP_START_S = 960.0
DEMO_STEP_STOP_S = 2400.0


@dataclass(frozen=True)
class DemoMember:
    """One suspension of the demo: its plant (seed, family variation) and its replay."""

    suspension: str
    seed: int
    variation: float
    session: str
    ready: str  # the file under demo/ that says it is built
    files: str  # the folder under demo/ it is written to
    prefix: str  # of its recording ids
    step: bool  # the chain-x1 step of the first alarm (WE's)


DEMO_MEMBERS = (
    DemoMember("WE", 0, 0.0, DEMO_SESSION, "ready.json", "files", "demo-", True),
    DemoMember("WI", 1, 1.0, "demo-WI", "ready-WI.json", "files-WI", "demo-WI-", False),
)


def _write_demo(
    out_dir: str, parts: str = "all", member: DemoMember = DEMO_MEMBERS[0]
) -> dict[str, Any]:  # pragma: no cover
    import recordings

    step: dict[str, Any] = {}
    if member.step:
        # chain-x1 (0.62 Hz) +1 % from just after the 900 s reference period to 40 min:
        # the demo's first alarm (fires about 150 s later) and its resolution
        step = {
            "step_mode": DEMO_STEP_MODE,
            "step_start_s": DEMO_STEP_START_S,
            "step_stop_s": DEMO_STEP_STOP_S,
            "step_factor": 1.01,
        }
    # 900 s excitations identify the demo's model as well as the paper's 1800 s for the
    # tracked modes (bench/detection.py uses the same) and halve the first start
    demo = recordings.write_demo(
        out_dir,
        seed=member.seed,
        variation=member.variation,
        suspension=member.suspension,
        experiment_s=900.0,
        drift_k=4.4,
        drift_ramp_s=1800.0,
        drift_start_s=1800.0,
        parts=parts,
        **step,
    )
    return {
        "experiments": {k: str(v) for k, v in demo.experiments.items()},
        "ambient": str(demo.ambient),
    }


def _identify(
    paths: list[str], inputs: list[str], outputs: list[str], suspension: str = "WE"
) -> Identified:  # pragma: no cover
    return identify_recordings(
        paths,
        inputs,
        outputs,
        order=30,
        name=f"{suspension} demo: N4SID from the three excitations",
    )


class DemoRunner:
    """Builds (once) and starts the demo in the background."""

    def __init__(
        self,
        *,
        settings: Settings,
        sessions: SessionManager,
        recordings: RecordingStore,
        models: ModelStore,
    ) -> None:
        self.settings = settings
        self.sessions = sessions
        self.recordings = recordings
        self.models = models
        self.root: Path = settings.data_dir / "demo"
        self.state: dict[str, Any] = {"state": "off", "progress": 0.0, "detail": None}
        self.task: asyncio.Task[None] | None = None
        self.watcher: asyncio.Task[None] | None = None

    def start(self) -> None:
        """Start the background task (returns at once)."""
        members = {m.suspension: "queued" for m in DEMO_MEMBERS}
        self.state = {"state": "starting", "progress": 0.0, "detail": None, "members": members}
        self.task = asyncio.create_task(self._run(), name="demo")

    async def stop(self) -> None:
        """Cancel the background tasks."""
        for task in (self.task, self.watcher):
            if task is not None:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task

    def _set(self, state: str, progress: float, detail: str | None = None) -> None:
        members = self.state.get("members", {})
        self.state = {"state": state, "progress": progress, "detail": detail, "members": members}

    def _phase(self, member: DemoMember, phase: str, progress: float) -> None:
        """Note a member's phase; WE's is the demo's state until its replay runs."""
        self.state["members"] = {**self.state.get("members", {}), member.suspension: phase}
        if member is DEMO_MEMBERS[0]:
            self._set(phase, progress, self.state.get("detail"))

    async def _run(self) -> None:
        first = DEMO_MEMBERS[0]
        try:
            await self._start_member(first, fast=self.settings.demo_fast_start)
            self._set("running", 1.0, f"session {first.session}")
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            log.exception("the demo could not be built")
            self._set("failed", self.state.get("progress", 0.0), f"{type(exc).__name__}: {exc}")
            return
        for member in DEMO_MEMBERS[1:]:
            try:
                await self._start_member(member, fast=False)
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # the first suspension's demo plays on
                log.exception("the demo of %s could not be built", member.suspension)
                self._phase(member, f"failed: {type(exc).__name__}: {exc}", 1.0)

    async def _start_member(self, member: DemoMember, *, fast: bool) -> None:
        """Build (once) and start the looping replay of one suspension's ambient session."""
        info = await self.ensure_built(member)
        self._phase(member, "starting replay", 0.95)
        sess = await self.sessions.create_replay(
            info["ambient_id"],
            [info["model_id"]],
            speed=0.0 if fast else self.settings.demo_speed,
            loop=True,
            sid=member.session,
        )
        if fast:
            self.watcher = asyncio.create_task(self._slow_down(sess), name="demo-speed")
        self._phase(member, "running", 1.0)

    async def _slow_down(self, sess: Any) -> None:
        """Replay as fast as the worker goes until the first alarm fires, then at demo speed.

        A first start should show an alarm within a minute even on a loaded machine, where
        a fixed 120x replay fell behind; once one has fired (or the replay is past the demo
        step plus an hour without one), the demo plays at ``demo_speed``.
        """
        give_up_s = DEMO_STEP_START_S + 3600.0
        try:
            while True:
                await asyncio.sleep(0.1)
                if sess.state in ("failed", "finished"):
                    return
                fired = any(a.state == "firing" for a in sess.alarms.list())
                if fired or sess.position_s >= give_up_s:
                    await sess.control("speed", speed=self.settings.demo_speed)
                    return
        except asyncio.CancelledError:
            raise
        except Exception:  # the demo plays on at its current speed
            log.exception("the demo's replay speed could not be set")

    async def ensure_built(self, member: DemoMember = DEMO_MEMBERS[0]) -> dict[str, Any]:
        """Build a member's demo unless its ready file says it exists; return its ids."""
        ready = self.root / member.ready
        if ready.is_file():
            info: dict[str, Any] = json.loads(ready.read_bytes())
            return info
        info = await self._build(member)
        atomic_write_bytes(ready, json.dumps(info).encode())
        return info

    async def _build(self, m: DemoMember) -> dict[str, Any]:
        self.root.mkdir(parents=True, exist_ok=True)
        self._phase(m, "simulating the demo recordings", 0.05)
        out = str(self.root / m.files)
        # the ambient session (the longest file) is written in a second process while the
        # excitations are written and the model identified from them: the first start
        # waits for the longer of the two, not their sum
        ambient = asyncio.create_task(run_in_subprocess(_write_demo, out, "ambient", m))
        try:
            files = await run_in_subprocess(_write_demo, out, "experiments", m)
            # off the event loop: a running suspension's replay streams meanwhile
            ids = {
                k: await asyncio.to_thread(self._register, k, path, m)
                for k, path in files["experiments"].items()
            }
            self._phase(m, "identifying the observer model (N4SID, order 30)", 0.4)
            exp = [ids[k] for k in files["experiments"]]
            paths = [str(self.recordings.path(r)) for r in exp]
            summ = self.recordings.get(exp[0])
            ins, outs = default_signals(summ["signals"])
            result = await run_in_subprocess(_identify, paths, ins, outs, m.suspension)
            self._phase(m, "simulating the ambient session", 0.9)
            amb = await ambient
        finally:
            if not ambient.done():
                ambient.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await ambient
        ids["ambient"] = await asyncio.to_thread(self._register, "ambient", amb["ambient"], m)
        doc = result.document
        entry = await asyncio.to_thread(
            self.models.add,
            parse_document(doc),
            suspension=result.suspension,
            extra={**doc, **result.extra()},
        )
        return {"ambient_id": ids["ambient"], "model_id": entry.id, "recordings": ids}

    def _register(self, name: str, path: str, member: DemoMember = DEMO_MEMBERS[0]) -> str:
        """Move one written demo recording into the recording store; return its id."""
        src = Path(path)
        rid = f"{member.prefix}{name}"
        dst = self.recordings.root / f"{rid}.mcap"
        src.replace(dst)
        self.recordings.add_file(dst, name=src.name, demo=True, rid=rid)
        return rid
