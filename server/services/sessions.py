"""Sessions: a replay of a recording, or a live stream from ``WS /ws/ingest``.

A :class:`Session` is the driver: its task asks the session's worker for the blocks up to
the position the clock says (``speed`` 1 = real time, 0 = as fast as the worker goes), or
hands it a live session's whole blocks (:mod:`.live`), and gives the worker's events to
its :class:`~.session_events.EventDispatch` (alarms, trends, frames, published through
:mod:`.publisher`, which coalesces). Its state is an enum moved only by
:meth:`Session._transition` through the table of :mod:`.session_state`; its start-up
phase (:mod:`.startup`) only forward. A worker that dies is restarted at the same
position; alarms live here, not in the worker, so they are untouched.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
from typing import Any, Literal

from pydantic import BaseModel

from ..messages import AlarmInfo, AlarmMessage, StartupProgress, StatusMessage, dump
from ..settings import Settings
from .alarms import AlarmDB, AlarmEngine, Thresholds
from .clock import Clock
from .errors import ConflictError, InvalidInputError
from .events import Event
from .fanout import Fanout
from .live import LiveBuffer
from .pipeline import PipelineConfig
from .publisher import Publisher
from .session_events import EventDispatch
from .session_state import Action, SessionState, next_state
from .startup import Startup
from .trends import TrendStore
from .worker import WorkerDiedError, WorkerHandle, WorkerPool

__all__ = ["Session"]

log = logging.getLogger("modescope.sessions")


class Session:
    """One replay or live session."""

    def __init__(
        self,
        *,
        sid: str,
        kind: Literal["replay", "live"],
        cfg: PipelineConfig,
        settings: Settings,
        clock: Clock,
        alarm_db: AlarmDB,
        pool: WorkerPool,
        recording: str | None,
        model_ids: list[str],
        speed: float,
        loop: bool,
        start_s: float = 0.0,
        thresholds: Thresholds | None = None,
    ) -> None:
        self.id = sid
        self.kind = kind
        self.settings = settings
        self.clock = clock
        self.recording = recording
        self.model_ids = model_ids
        self.speed = float(speed)
        self.loop = loop
        self._state = SessionState.LIVE if kind == "live" else SessionState.STARTING
        self.detail: str | None = None
        self.worker = WorkerHandle(cfg, pool=pool)
        self.worker.position_s = start_s
        self.fanout = Fanout(
            sid,
            max_clients=settings.max_clients_per_session,
            queue_frames=settings.client_queue_frames,
        )
        self.publisher = Publisher(
            self.fanout,
            sid,
            frame_interval_s=settings.frame_interval_s,
            position_s=lambda: self.position_s,
        )
        self.alarms = AlarmEngine(alarm_db, sid, thresholds)
        if kind == "replay" and start_s == 0.0:
            # a replay that starts from the beginning again (the demo after a server
            # restart): the previous run's open alarms are closed, history kept
            self.alarms.new_pass(0.0, "closed: the session started again")
        self.dispatch = EventDispatch(
            cfg, self.publisher, self.alarms, lambda: self.position_s, fill_start_s=start_s
        )
        self.info: dict[str, Any] = {}
        self._startup = Startup(
            self.dispatch, n_models=len(model_ids), shared_with=lambda: self.worker.shared_with
        )
        self._live: LiveBuffer | None = None
        self._target_s = start_s
        self._wake = asyncio.Event()
        self._lock = asyncio.Lock()
        self._task: asyncio.Task[None] | None = None
        self._stopping = False
        self._last_status_wall = -math.inf
        self.ready = asyncio.Event()
        #: clock time the session last took a sample (the fleet's data age); None before
        self.last_data_s: float | None = None

    # ------------------------------------------------------------------ views
    @property
    def state(self) -> SessionState:
        """Where the session is (changed only by :meth:`_transition`)."""
        return self._state

    @property
    def trends(self) -> TrendStore:
        """The session's trend history."""
        return self.dispatch.trends

    @property
    def position_s(self) -> float:
        """Session time of the last processed sample."""
        return self.worker.position_s

    @property
    def duration_s(self) -> float | None:
        """Recording length (None when live or not yet known)."""
        d = self.info.get("duration_s")
        return None if d is None else float(d)

    def state_dict(self) -> dict[str, Any]:
        """Return the body of ``GET /api/sessions/{id}``."""
        return {
            "id": self.id,
            "state": self.state.value,
            "kind": self.kind,
            "position_s": self.position_s,
            "duration_s": self.duration_s,
            "speed": self.speed,
            "recording": self.recording,
            "suspension": self.suspension,
            "models": self.model_ids,
            "loop": self.loop,
            "worker_restarts": self.worker.restarts,
            "clients": len(self.fanout.clients),
            "detail": self.detail,
            "thresholds": dataclasses.asdict(self.alarms.th),
            "calibrations": self.alarms.calibrations(),
            "startup": self.startup().model_dump(),
        }

    @property
    def suspension(self) -> str:
        """The suspension: a live session's from its start, a replay's from its recording."""
        return str(self.info.get("suspension") or self.worker.cfg.extra.get("suspension", ""))

    def startup(self) -> StartupProgress:
        """How far the session's start has come (see :mod:`.startup`)."""
        return self._startup.progress(self.position_s)

    def status_message(self) -> StatusMessage:
        """Return a ``status`` frame of the current state."""
        d = self.state_dict()
        for k in ("id", "clients", "thresholds", "calibrations", "startup"):
            d.pop(k)
        d["startup"] = self.startup()
        return StatusMessage(t=self.position_s, session=self.id, **d)

    def greeting(self) -> list[str]:
        """Frames a newly connected client gets first (status, static frames, latest modes)."""
        frames: list[BaseModel] = [self.status_message(), *self.dispatch.static_frames]
        frames.extend(self.dispatch.latest_modes.values())
        frames.extend(self.dispatch.latest_health.values())
        frames.extend(self.dispatch.agreement.latest)
        frames.extend(
            AlarmMessage(t=self.position_s, session=self.id, alarm=a)
            for a in self.alarms.list()
            if a.state != "resolved"
        )
        return [
            dump(f.model_copy(update={"seq": self.fanout.seq, "session": self.id})) for f in frames
        ]

    # ------------------------------------------------------------------ publishing
    def publish(self, msg: BaseModel) -> None:
        """Send a frame to every client (see :mod:`.publisher`)."""
        self.publisher.publish(msg)

    def publish_alarm(self, alarm: AlarmInfo) -> None:
        """Publish an alarm's new state (after an operator action)."""
        self.publish(AlarmMessage(t=self.position_s, alarm=alarm))

    def _status(self) -> None:
        self.publish(self.status_message())

    # ------------------------------------------------------------------ lifecycle
    def _transition(self, action: Action) -> None:
        """Move the state machine by ``action`` (ConflictError when the table refuses)."""
        self._state = next_state(self._state, action)

    def _fail(self, detail: str) -> None:
        self._transition(Action.FAIL)
        self.detail = detail
        self.ready.set()
        self._status()

    async def start(self, *, play: bool = True) -> None:
        """Open the worker and start the driver task."""
        self._task = asyncio.create_task(self._run(play), name=f"session-{self.id}")

    async def _open(self) -> None:
        self._status()  # the worker phase
        await self.worker.started()
        self._startup.to("observers")
        self._status()
        self.info = await self.worker.open()
        self.dispatch.load(self.info)
        if self.kind == "live":
            nb = max(1, round(self.worker.cfg.block_s * float(self.info["sample_rate_hz"])))
            self._live = LiveBuffer(self.info["signals"], nb)

    async def _run(self, play: bool) -> None:
        try:
            await self._drive(play)
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # never a silent death of the driver
            log.exception("session %s failed", self.id)
            self._fail(f"the session failed: {exc}")

    async def _drive(self, play: bool) -> None:
        try:
            await self._open()
        except Exception as exc:  # a broken recording or model: the session fails, not the server
            self._fail(f"the session could not start: {exc}")
            return
        if self.kind == "replay":
            self._transition(Action.PLAY if play else Action.PAUSE)
        self.ready.set()
        for f in self.dispatch.static_frames:
            self.publish(f)
        self._startup.to("warmup")
        self._startup.check_warm(self.position_s)
        self._status()
        if self.kind == "live":
            return
        last = self.clock.now()
        while not self._stopping:
            if self.state is not SessionState.PLAYING:
                self._wake.clear()
                await self._wake.wait()
                last = self.clock.now()
                continue
            now = self.clock.now()
            fast = self.speed == 0
            if fast:
                self._target_s = self.position_s + 6 * self.worker.cfg.fast_block_s
            else:
                self._target_s = max(self._target_s, self.position_s) + (now - last) * self.speed
            last = now
            try:
                async with self._lock:
                    if self.state is not SessionState.PLAYING:  # paused while we waited
                        continue
                    before = self.position_s
                    events = await self.worker.advance(self._target_s, fast=fast)
                    if self.position_s > before:
                        self.last_data_s = self.clock.now()
                    self._handle(events)
            except WorkerDiedError as exc:
                self.detail = str(exc)
                self._status()
                continue
            except Exception as exc:
                log.exception("session %s failed", self.id)
                self._fail(f"the session failed: {exc}")
                return
            if await self._at_end():
                continue  # finished: the loop waits for a play or a seek
            if self.clock.now() - self._last_status_wall >= 1.0:
                self._last_status_wall = self.clock.now()
                self._status()
            if fast:
                await asyncio.sleep(0)
            else:
                await self.clock.sleep(self.settings.tick_s)

    async def _at_end(self) -> bool:
        """At the end of the recording loop back to the start, or finish (then True)."""
        dur = self.duration_s
        if dur is None or self.position_s < dur - 1e-6:
            return False
        if self.loop:
            async with self._lock:
                await self._from_zero("closed: the replay looped")
            self._status()
            return False
        self._transition(Action.END)
        self._status()
        return True

    async def control(
        self, action: str, *, position_s: float | None = None, speed: float | None = None
    ) -> dict[str, Any]:
        """Apply play / pause / seek / restart / speed; return the new state."""
        if self.kind == "live":
            raise ConflictError("a live session cannot be paused, sought or sped up")
        if self.state is SessionState.FAILED:
            raise ConflictError(f"session {self.id} has failed: {self.detail}")
        if action in ("play", "pause"):
            async with self._lock:  # no block is processed after a pause is answered
                self._transition(Action(action))
        elif action == "seek":
            if position_s is None:
                raise InvalidInputError("seek needs position_s")
            dur = self.duration_s
            if dur is not None and position_s > dur:
                raise InvalidInputError(
                    f"position_s {position_s:g} is past the end of the recording ({dur:g} s)"
                )
            async with self._lock:
                await self.worker.seek(position_s)
            self._target_s = self.position_s
            self.dispatch.windows_restart(self.position_s)
            self._transition(Action.SEEK)
        elif action == "restart":
            await self._restart()
        elif action == "speed":
            if speed is None:
                raise InvalidInputError("speed needs speed (1 = real time, 0 = fast as possible)")
            self.speed = float(speed)
        else:
            raise InvalidInputError(f"unknown action {action!r}")
        self._wake.set()
        self._status()
        return self.state_dict()

    async def _restart(self) -> None:
        """From zero, playing: what a loop does at the end, on the operator's word."""
        async with self._lock:
            self._transition(Action.RESTART)
            await self._from_zero("closed: the replay was restarted from zero")

    async def _from_zero(self, reason: str) -> None:
        """Go back to zero, a new pass of the alarms (the open ones closed for ``reason``)."""
        await self.worker.seek(0.0)
        closed = self.alarms.new_pass(0.0, reason)
        self._target_s = 0.0
        self.dispatch.windows_restart(0.0)
        for a in closed:
            self.publish(AlarmMessage(t=0.0, alarm=a))

    async def ingest(self, signals: dict[str, list[float]]) -> None:
        """Feed live samples (live sessions only); whole blocks go to the worker."""
        if self._live is None:
            raise ConflictError(f"session {self.id} takes no live samples")
        blocks = self._live.add(signals)
        if blocks is not None:
            async with self._lock:
                try:
                    events = await self.worker.feed(blocks)
                except WorkerDiedError as exc:  # rebuilt where it was: the blocks again
                    self.detail = str(exc)
                    self._status()
                    events = await self.worker.feed(blocks)
                self.last_data_s = self.clock.now()
                self._handle(events)
        if self.clock.now() - self._last_status_wall >= 1.0:
            self._last_status_wall = self.clock.now()
            self._status()

    async def stop(self) -> None:
        """Stop the driver and the worker; tell the clients."""
        self._stopping = True
        self._wake.set()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task
        self.publisher.cancel()
        await self.worker.close()
        for c in tuple(self.fanout.clients):
            self.fanout.remove(c)
            c.ready.set()

    async def crash_worker(self) -> None:
        """Kill the worker (tests and the bench): the handle restarts it at once."""
        with contextlib.suppress(WorkerDiedError):
            async with self._lock:
                await self.worker.crash()
        self.detail = "the session's worker died and was restarted"
        self._status()

    # ------------------------------------------------------------------ events
    def _handle(self, events: list[Event]) -> None:
        self.dispatch.handle(events)
        if self._startup.check_warm(self.position_s):
            self._status()
