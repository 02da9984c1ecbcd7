"""The embedded demo: simulated recordings, identified models, a looping replay.

On a first start (no ``demo/ready.json`` under the data dir) a background task writes the
demo set with :func:`recordings.write_demo` (three 900 s excitations of suspension WE and
a two-hour ambient session with an IP temperature drift of 4.4 K, -3 % on IP-x, over 30
minutes from 900 s on, after the alarms' reference period: the detection floor of
``bench/detection.py``; and a +1 % step of chain-x1 from 960 s to 2400 s, the first
alarm), identifies one observer model from the three excitations together with
:func:`observer.n4sid` (in a worker process), and starts a looping replay of the ambient
session (session id ``demo``), as fast as it goes until the first alarm has fired, then at
``demo_speed``. Later starts find ``ready.json`` and only start the replay.
``/api/health`` answers throughout and reports ``demo.state`` and ``demo.progress``.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from pathlib import Path
from typing import Any

from ..settings import Settings
from .identification import Identified, default_signals, identify_recordings
from .models import ModelStore, parse_document
from .recordings import RecordingStore
from .session_manager import SessionManager
from .storage import atomic_write_bytes
from .worker import run_in_subprocess

__all__ = ["DEMO_SESSION", "DemoRunner"]

log = logging.getLogger("modescope.demo")

DEMO_SESSION = "demo"
DEMO_STEP_MODE = 7  # the plant's chain-x1
DEMO_STEP_START_S = 960.0
DEMO_STEP_STOP_S = 2400.0


def _write_demo(out_dir: str, parts: str = "all") -> dict[str, Any]:  # pragma: no cover
    import recordings

    # 900 s excitations identify the demo's model as well as the paper's 1800 s for the
    # tracked modes (bench/detection.py uses the same) and halve the first start
    demo = recordings.write_demo(
        out_dir,
        seed=0,
        experiment_s=900.0,
        drift_k=4.4,
        drift_ramp_s=1800.0,
        drift_start_s=1800.0,
        # chain-x1 (0.62 Hz) +1 % from just after the 900 s reference period to 40 min:
        # the demo's first alarm (fires about 150 s later) and its resolution
        step_mode=DEMO_STEP_MODE,
        step_start_s=DEMO_STEP_START_S,
        step_stop_s=DEMO_STEP_STOP_S,
        step_factor=1.01,
        parts=parts,
    )
    return {
        "experiments": {k: str(v) for k, v in demo.experiments.items()},
        "ambient": str(demo.ambient),
    }


def _identify(
    paths: list[str], inputs: list[str], outputs: list[str]
) -> Identified:  # pragma: no cover
    return identify_recordings(
        paths, inputs, outputs, order=30, name="WE demo: N4SID from the three excitations"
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
        self.state = {"state": "starting", "progress": 0.0, "detail": None}
        self.task = asyncio.create_task(self._run(), name="demo")

    async def stop(self) -> None:
        """Cancel the background tasks."""
        for task in (self.task, self.watcher):
            if task is not None:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task

    def _set(self, state: str, progress: float, detail: str | None = None) -> None:
        self.state = {"state": state, "progress": progress, "detail": detail}

    async def _run(self) -> None:
        try:
            info = await self.ensure_built()
            self._set("starting replay", 0.95)
            st = self.settings
            sess = await self.sessions.create_replay(
                info["ambient_id"],
                [info["model_id"]],
                speed=0.0 if st.demo_fast_start else st.demo_speed,
                loop=True,
                sid=DEMO_SESSION,
            )
            if st.demo_fast_start:
                self.watcher = asyncio.create_task(self._slow_down(sess), name="demo-speed")
            self._set("running", 1.0, f"session {sess.id}")
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            log.exception("the demo could not be built")
            self._set("failed", self.state.get("progress", 0.0), f"{type(exc).__name__}: {exc}")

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

    async def ensure_built(self) -> dict[str, Any]:
        """Build the demo unless ``ready.json`` says it exists; return its ids."""
        ready = self.root / "ready.json"
        if ready.is_file():
            info: dict[str, Any] = json.loads(ready.read_bytes())
            return info
        info = await self._build()
        atomic_write_bytes(ready, json.dumps(info).encode())
        return info

    async def _build(self) -> dict[str, Any]:
        self.root.mkdir(parents=True, exist_ok=True)
        self._set("simulating the demo recordings", 0.05)
        out = str(self.root / "files")
        # the ambient session (the longest file) is written in a second process while the
        # excitations are written and the model identified from them: the first start
        # waits for the longer of the two, not their sum
        ambient = asyncio.create_task(run_in_subprocess(_write_demo, out, "ambient"))
        try:
            files = await run_in_subprocess(_write_demo, out, "experiments")
            ids = {name: self._register(name, path) for name, path in files["experiments"].items()}
            self._set("identifying the observer model (N4SID, order 30)", 0.4)
            exp = [ids[k] for k in files["experiments"]]
            paths = [str(self.recordings.path(r)) for r in exp]
            summ = self.recordings.get(exp[0])
            ins, outs = default_signals(summ["signals"])
            result = await run_in_subprocess(_identify, paths, ins, outs)
            self._set("simulating the ambient session", 0.9)
            amb = await ambient
        finally:
            if not ambient.done():
                ambient.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await ambient
        ids["ambient"] = self._register("ambient", amb["ambient"])
        doc = result.document
        entry = self.models.add(
            parse_document(doc), suspension=result.suspension, extra={**doc, **result.extra()}
        )
        return {"ambient_id": ids["ambient"], "model_id": entry.id, "recordings": ids}

    def _register(self, name: str, path: str) -> str:
        """Move one written demo recording into the recording store; return its id."""
        src = Path(path)
        rid = f"demo-{name}"
        dst = self.recordings.root / f"{rid}.mcap"
        src.replace(dst)
        self.recordings.add_file(dst, name=src.name, demo=True, rid=rid)
        return rid
