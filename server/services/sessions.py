"""Sessions: a replay of a recording, or a live stream from ``WS /ws/ingest``.

A replay is an explicit state machine (:data:`TRANSITIONS`): ``starting`` -> ``playing``
<-> ``paused`` -> ``finished`` (or ``failed``), with seek and speed in any state but
``failed``. Its driver task asks the session's worker for the blocks up to the position the
clock says (``speed`` 1 = real time, 0 = as fast as the worker goes), turns the worker's
events into websocket frames, trends and alarm inputs, and publishes them through the
session's :class:`~server.services.fanout.Fanout`. A worker that dies is restarted at the
same position; alarms live here, not in the worker, so they are untouched.

``modes`` and ``health`` frames are coalesced per model to at most one per
``frame_interval_s`` of wall time (the newest kept, sent when the interval is over): at
100x a replay makes ~200 of them a second, more than a screen can draw. Sequence numbers
are given when a frame is sent, so coalescing leaves no gaps; alarm, status, bode, hsv
and trend frames are never held, and a status frame (a pause, the end) first sends what
is held. The blocks of one worker call arrive together: only each model's newest frame of
them is sent. Trends and alarms see every block.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import time
import uuid
from collections.abc import Callable
from typing import Any, Literal

from pydantic import BaseModel

from observer import nis_bounds, whiteness_bound

from ..messages import (
    AlarmMessage,
    BodeMessage,
    ComplexMatrix,
    HealthMessage,
    HsvMessage,
    ModeSample,
    ModesMessage,
    StatusMessage,
    TrendMessage,
    TrendPoint,
    dump,
)
from .alarms import AlarmDB, AlarmEngine, Thresholds
from .clock import Clock
from .errors import ConflictError, InvalidInputError, LimitError, NotFoundError
from .events import BlockEvent, BodeEvent, Event, NoDataEvent, TrackEvent
from .fanout import Fanout
from .pipeline import PipelineConfig
from .trends import Bin, TrendStore
from .worker import WorkerDiedError, WorkerHandle

__all__ = ["TRANSITIONS", "Session", "SessionManager", "trend_points"]

log = logging.getLogger("modescope.sessions")

_COALESCED = ("modes", "health")

State = Literal["starting", "playing", "paused", "finished", "failed", "live"]

# (state, action) -> new state; an action absent here is refused with 409.
TRANSITIONS: dict[tuple[str, str], str] = {
    ("starting", "play"): "playing",
    ("starting", "pause"): "paused",
    ("playing", "play"): "playing",
    ("playing", "pause"): "paused",
    ("paused", "play"): "playing",
    ("paused", "pause"): "paused",
    ("finished", "play"): "playing",
    ("finished", "pause"): "finished",
    ("playing", "end"): "finished",
    ("playing", "fail"): "failed",
    ("paused", "fail"): "failed",
    ("starting", "fail"): "failed",
    ("live", "fail"): "failed",
}


def trend_points(bins: list[Bin]) -> list[TrendPoint]:
    """Convert trend bins to message points (empty bins have null values)."""
    return [
        TrendPoint(
            t_s=b.t_s,
            min=b.min if b.n else None,
            mean=b.mean if b.n else None,
            max=b.max if b.n else None,
            n=b.n,
        )
        for b in bins
    ]


class Session:
    """One replay or live session."""

    def __init__(
        self,
        *,
        sid: str,
        kind: Literal["replay", "live"],
        cfg: PipelineConfig,
        settings: Any,
        clock: Clock,
        alarm_db: AlarmDB,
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
        self.state: State = "live" if kind == "live" else "starting"
        self.detail: str | None = None
        self.worker = WorkerHandle(cfg, mode=settings.worker)
        self.worker.position_s = start_s
        self.fanout = Fanout(
            sid,
            max_clients=settings.max_clients_per_session,
            queue_frames=settings.client_queue_frames,
        )
        self.alarms = AlarmEngine(alarm_db, sid, thresholds)
        if kind == "replay" and start_s == 0.0:
            # a replay that starts from the beginning again (the demo after a server
            # restart): the previous run's open alarms are closed, history kept
            self.alarms.new_pass(0.0, "closed: the session started again")
        self.trends = TrendStore()
        self.info: dict[str, Any] = {}
        self.static_frames: list[BaseModel] = []
        self.latest_modes: dict[str, ModesMessage] = {}
        self.latest_health: dict[str, HealthMessage] = {}
        self._fill_start_s = start_s  # where the tracking windows started filling
        self._frame_interval_s = float(getattr(settings, "frame_interval_s", 0.0))
        self._held: dict[str, BaseModel] = {}
        self._sent_at: dict[str, float] = {}
        self._flush_handle: asyncio.TimerHandle | None = None
        self._batching = False  # inside _handle: only each model's newest frame is sent
        self._mode_state: dict[str, dict[int, dict[str, Any]]] = {}
        self._refs: dict[str, list[dict[str, Any]]] = {}
        self._target_s = start_s
        self._wake = asyncio.Event()
        self._lock = asyncio.Lock()
        self._task: asyncio.Task[None] | None = None
        self._stopping = False
        self._last_status_wall = -math.inf
        self._last_minute_trend = -math.inf
        self.ready = asyncio.Event()
        self.on_publish: Callable[[BaseModel], None] | None = None

    # ------------------------------------------------------------------ views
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
            "state": self.state,
            "kind": self.kind,
            "position_s": self.position_s,
            "duration_s": self.duration_s,
            "speed": self.speed,
            "recording": self.recording,
            "suspension": self.info.get("suspension", ""),
            "models": self.model_ids,
            "loop": self.loop,
            "worker_restarts": self.worker.restarts,
            "clients": len(self.fanout.clients),
            "detail": self.detail,
            "thresholds": dataclasses.asdict(self.alarms.th),
            "calibrations": self.alarms.calibrations(),
        }

    def status_message(self) -> StatusMessage:
        """Return a ``status`` frame of the current state."""
        d = self.state_dict()
        for k in ("id", "clients", "thresholds", "calibrations"):
            d.pop(k)
        return StatusMessage(t=self.position_s, session=self.id, **d)

    # ------------------------------------------------------------------ publishing
    def publish(self, msg: BaseModel) -> None:
        """Send a frame to every client (``modes`` and ``health`` coalesced, see the module).

        A ``status`` frame first sends the held frames, so a pause or the end of a replay
        leaves every client with the newest rows.
        """
        kind = str(getattr(msg, "type", ""))
        if kind == "status":
            self.flush_held()
        elif kind in _COALESCED and self._frame_interval_s > 0:
            key = f"{kind}/{getattr(msg, 'model', '')}"
            now = time.monotonic()
            if self._batching or now - self._sent_at.get(key, -math.inf) < self._frame_interval_s:
                self._held[key] = msg  # a newer one replaces it
                if not self._batching:
                    self._arm_flush()
                return
            self._held.pop(key, None)
            self._sent_at[key] = now
        self._emit(msg)

    def _emit(self, msg: BaseModel) -> None:
        """Give a frame its sequence number, serialise it once, offer it to every client."""
        seq = self.fanout.next_seq()
        msg = msg.model_copy(update={"seq": seq, "session": self.id})
        kind = str(getattr(msg, "type", ""))
        if kind in _COALESCED:  # what a client that lost frames gets again (Fanout.take)
            self.fanout.latest[f"{kind}/{getattr(msg, 'model', '')}"] = msg
        self.fanout.t = self.position_s
        self.fanout.publish_text(dump(msg))
        if self.on_publish is not None:
            self.on_publish(msg)

    def flush_held(self) -> None:
        """Send every held (coalesced) frame now."""
        if self._flush_handle is not None:
            self._flush_handle.cancel()
            self._flush_handle = None
        held, self._held = self._held, {}
        now = time.monotonic()
        for key, msg in held.items():
            self._sent_at[key] = now
            self._emit(msg)

    def _flush_due(self) -> None:
        """Send the held frames whose interval is over; the others when it is."""
        now = time.monotonic()
        for key in [
            k for k in self._held if now - self._sent_at.get(k, -math.inf) >= self._frame_interval_s
        ]:
            self._sent_at[key] = now
            self._emit(self._held.pop(key))
        if self._held:
            self._arm_flush()

    def _arm_flush(self) -> None:
        if self._flush_handle is not None:
            return
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:  # no loop (a synchronous caller): send at once
            self.flush_held()
            return
        self._flush_handle = loop.call_later(self._frame_interval_s, self.flush_held)

    def publish_alarm(self, alarm: Any) -> None:
        """Publish an alarm's new state (after an operator action)."""
        self.publish(AlarmMessage(t=self.position_s, alarm=alarm))

    def greeting(self) -> list[str]:
        """Frames a newly connected client gets first (status, static frames, latest modes)."""
        frames: list[BaseModel] = [self.status_message(), *self.static_frames]
        frames.extend(self.latest_modes.values())
        frames.extend(self.latest_health.values())
        frames.extend(
            AlarmMessage(t=self.position_s, session=self.id, alarm=a)
            for a in self.alarms.list()
            if a.state != "resolved"
        )
        return [
            dump(f.model_copy(update={"seq": self.fanout.seq, "session": self.id})) for f in frames
        ]

    # ------------------------------------------------------------------ lifecycle
    async def start(self, *, play: bool = True) -> None:
        """Open the worker and start the driver task."""
        self._task = asyncio.create_task(self._run(play), name=f"session-{self.id}")

    async def _open(self) -> None:
        self.info = await self.worker.open()
        self._build_static()

    def _build_static(self) -> None:
        self.static_frames = []
        t = self.position_s
        for m in self.info.get("models", []):
            mid = m["model"]
            self._refs[mid] = m["modes"]
            self._mode_state.setdefault(mid, {})
            self.static_frames.append(HsvMessage(t=t, model=mid, values=m["hsv"]))
            self.static_frames.append(
                BodeMessage(
                    t=t,
                    model=mid,
                    freq_hz=m["freq_hz"],
                    inputs=m["inputs"],
                    outputs=m["outputs"],
                    model_response=ComplexMatrix(re=m["H"][0], im=m["H"][1]),
                    modal_response=ComplexMatrix(re=m["H_modal"][0], im=m["H_modal"][1]),
                )
            )

    async def _run(self, play: bool) -> None:
        try:
            await self._drive(play)
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # never a silent death of the driver
            log.exception("session %s failed", self.id)
            self.state = "failed"
            self.detail = f"the session failed: {exc}"
            self.ready.set()
            self.publish(self.status_message())

    async def _drive(self, play: bool) -> None:
        try:
            await self._open()
        except Exception as exc:  # a broken recording or model: the session fails, not the server
            self.state = "failed"
            self.detail = f"the session could not start: {exc}"
            self.ready.set()
            self.publish(self.status_message())
            return
        if self.kind == "replay":
            self.state = "playing" if play else "paused"
        self.ready.set()
        for f in self.static_frames:
            self.publish(f)
        self.publish(self.status_message())
        if self.kind == "live":
            return
        last = self.clock.now()
        while not self._stopping:
            if self.state != "playing":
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
                    if self.state != "playing":  # paused while we waited for the lock
                        continue
                    events = await self.worker.advance(self._target_s, fast=fast)
                    self._handle(events)
            except WorkerDiedError as exc:
                self.detail = str(exc)
                self.publish(self.status_message())
                continue
            except Exception as exc:
                log.exception("session %s failed", self.id)
                self._transition("fail")
                self.detail = f"the session failed: {exc}"
                self.publish(self.status_message())
                return
            dur = self.duration_s
            if dur is not None and self.position_s >= dur - 1e-6:
                if self.loop:
                    async with self._lock:
                        await self.worker.seek(0.0)
                        closed = self.alarms.new_pass(0.0, "closed: the replay looped")
                    self._target_s = 0.0
                    self._windows_restart(0.0)
                    for a in closed:
                        self.publish(AlarmMessage(t=0.0, alarm=a))
                    self.publish(self.status_message())
                else:
                    self._transition("end")
                    self.publish(self.status_message())
                    continue
            if self.clock.now() - self._last_status_wall >= 1.0:
                self._last_status_wall = self.clock.now()
                self.publish(self.status_message())
            if fast:
                await asyncio.sleep(0)
            else:
                await self.clock.sleep(self.settings.tick_s)

    def _windows_restart(self, t_s: float) -> None:
        """Note that the worker's tracking windows fill again from ``t_s`` (a seek, a loop).

        The modes' last estimates belong to another stretch of the recording: they are
        dropped, and each mode warms up again until the tracker has an estimate from the
        new stretch (or its window is full).
        """
        self._fill_start_s = t_s
        for st in self._mode_state.values():
            st.clear()

    def _transition(self, action: str) -> None:
        new = TRANSITIONS.get((self.state, action))
        if new is None:
            raise ConflictError(f"cannot {action} a session that is {self.state}")
        self.state = new  # type: ignore[assignment,unused-ignore]

    async def control(
        self, action: str, *, position_s: float | None = None, speed: float | None = None
    ) -> dict[str, Any]:
        """Apply play / pause / seek / speed; return the new state."""
        if self.kind == "live":
            raise ConflictError("a live session cannot be paused, sought or sped up")
        if self.state == "failed":
            raise ConflictError(f"session {self.id} has failed: {self.detail}")
        if action in ("play", "pause"):
            async with self._lock:  # no block is processed after a pause is answered
                self._transition(action)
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
            self._windows_restart(self.position_s)
            if self.state == "finished":
                self.state = "paused"
        elif action == "speed":
            if speed is None:
                raise InvalidInputError("speed needs speed (1 = real time, 0 = fast as possible)")
            self.speed = float(speed)
        else:
            raise InvalidInputError(f"unknown action {action!r}")
        self._wake.set()
        self.publish(self.status_message())
        return self.state_dict()

    async def ingest(self, signals: dict[str, list[float]]) -> None:
        """Feed live samples (live sessions only)."""
        async with self._lock:
            events = await self.worker.feed(signals)
            self._handle(events)
        if self.clock.now() - self._last_status_wall >= 1.0:
            self._last_status_wall = self.clock.now()
            self.publish(self.status_message())

    async def stop(self) -> None:
        """Stop the driver and the worker; tell the clients."""
        self._stopping = True
        self._wake.set()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task
        if self._flush_handle is not None:
            self._flush_handle.cancel()
            self._flush_handle = None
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
        self.publish(self.status_message())

    # ------------------------------------------------------------------ events
    def _handle(self, events: list[Event]) -> None:
        # one worker call's blocks arrive at once: their frames are coalesced to the newest
        self._batching = self._frame_interval_s > 0
        try:
            self._handle_events(events)
        finally:
            self._end_batch()

    def _end_batch(self) -> None:
        if self._batching:
            self._batching = False
            if self._held:
                self._flush_due()

    def _handle_events(self, events: list[Event]) -> None:
        changed = []
        for ev in events:
            match ev:
                case BlockEvent():
                    changed += self._on_block(ev.t, ev)
                    changed += self.alarms.observe_data(ev.t, True)
                case TrackEvent():
                    changed += self._on_track(ev.t, ev)
                case BodeEvent():
                    self._on_bode(ev.t, ev)
                case NoDataEvent():
                    changed += self.alarms.observe_data(ev.t, False)
        # the newest rows go first, as they did uncoalesced: behind 50 clients' trend frames
        # they reached them ~70 ms later (bench/server.py p95 latency 83 -> 154 ms)
        self._end_batch()
        for a in changed:
            self.publish(AlarmMessage(t=self.position_s, alarm=a))
        for res in ("1s", "1m"):
            fresh = self.trends.take_fresh(res)
            if fresh:
                self.publish(
                    TrendMessage(
                        t=self.position_s,
                        resolution=res,  # type: ignore[arg-type,unused-ignore]
                        series={k: trend_points(v) for k, v in fresh.items()},
                    )
                )

    def _on_block(self, t: float, ev: BlockEvent) -> list[Any]:
        mid = ev.model
        refs = self._refs.get(mid, [])
        st = self._mode_state.setdefault(mid, {})
        samples = []
        c = self.worker.cfg
        # the first estimate comes once the shorter of a window and the least window is full
        warm_s = min(c.tracking_window_s, c.tracking_min_window_s)
        for k, r in enumerate(refs):
            amp = ev.amplitude[k]
            vel = ev.velocity[k]
            self.trends.add(f"{mid}/{r['index']}/amplitude", t, amp)
            e = st.get(r["index"], {})
            tracked, why = self.alarms.tracking_status(mid, r["index"])
            warming = self.alarms.warming_up(mid, r["index"])
            if r.get("not_tracked"):  # the pipeline never tracks it: say why, for good
                warming, tracked, why = False, False, str(r["not_tracked"])
            elif not warming and not e and t < self._fill_start_s + warm_s:
                # after a seek: no estimate from this stretch yet, the window is refilling
                warming, tracked = True, False
                why = "no tracked estimate yet: the mode's window is refilling after a seek"
            left = max(0.0, self._fill_start_s + warm_s - t) if warming else None
            samples.append(
                ModeSample(
                    index=r["index"],
                    reference_frequency_hz=r["frequency_hz"],
                    reference_damping_ratio=r["damping_ratio"],
                    amplitude=amp,
                    velocity_amplitude=vel,
                    frequency_hz=e.get("frequency_hz"),
                    frequency_sigma_hz=e.get("frequency_sigma_hz"),
                    damping_ratio=e.get("damping_ratio"),
                    damping_sigma=e.get("damping_sigma"),
                    drift_sigma=e.get("drift_sigma"),
                    frequency_limits_hz=self.alarms.limits(
                        mid, r["index"], "frequency", r["frequency_hz"]
                    ),
                    damping_limits=self.alarms.limits(
                        mid, r["index"], "damping", r["damping_ratio"]
                    ),
                    tracked=tracked,
                    untracked_reason=why,
                    tracking_state="warming_up"
                    if warming
                    else "tracked"
                    if tracked
                    else "untracked",
                    warmup_left_s=left,
                )
            )
        msg = ModesMessage(t=t, model=mid, modes=samples)
        self.latest_modes[mid] = msg
        self.publish(msg)
        p, nis = ev.p, ev.nis
        self.trends.add(f"{mid}/nis", t, nis)
        health = HealthMessage(
            t=t,
            model=mid,
            nis=nis,
            nis_expected=float(p),
            nis_bounds=list(nis_bounds(p, ev.n)),
            whiteness=ev.whiteness,
            whiteness_bound=whiteness_bound(ev.whiteness_n),
            ok=bool(math.isfinite(nis) and nis < 4 * p),
        )
        self.latest_health[mid] = health
        self.publish(health)
        return self.alarms.observe_health(t, mid, nis / max(1, p))

    def _on_track(self, t: float, ev: TrackEvent) -> list[Any]:
        mid = ev.model
        mode = ev.mode
        ref = next((r for r in self._refs.get(mid, []) if r["index"] == mode), None)
        if ref is None:
            return []
        f = ev.frequency_hz
        z = ev.damping_ratio
        self.trends.add(f"{mid}/{mode}/frequency_hz", t, f)
        self.trends.add(f"{mid}/{mode}/damping_ratio", t, z)
        win = ev.window_s
        changed = self.alarms.observe_mode(
            t,
            mid,
            mode,
            "frequency",
            f,
            ref["frequency_hz"],
            ev.frequency_sigma_hz,
            win,
            fit_sigma=ev.fit_frequency_sigma_hz,
        )
        changed += self.alarms.observe_mode(
            t, mid, mode, "damping", z, ref["damping_ratio"], ev.damping_sigma, win
        )
        sig = ev.frequency_sigma_hz
        drift = (f - ref["frequency_hz"]) / sig if sig > 0 and math.isfinite(f) else None
        self._mode_state.setdefault(mid, {})[mode] = {
            "frequency_hz": f,
            "frequency_sigma_hz": sig,
            "damping_ratio": z,
            "damping_sigma": ev.damping_sigma,
            "drift_sigma": drift,
        }
        return changed

    def _on_bode(self, t: float, ev: BodeEvent) -> None:
        static = next((m for m in self.info.get("models", []) if m["model"] == ev.model), None)
        if static is None:
            return
        self.publish(
            BodeMessage(
                t=t,
                model=ev.model,
                freq_hz=ev.freq_hz,
                inputs=static["inputs"],
                outputs=static["outputs"],
                model_response=ComplexMatrix(re=ev.H_model[0], im=ev.H_model[1]),
                measured_response=ComplexMatrix(re=ev.H[0], im=ev.H[1]),
                coherence=ev.coherence,
            )
        )


class SessionManager:
    """Every running session, bounded by ``max_sessions``."""

    def __init__(self, hub: Any) -> None:
        self.hub = hub
        self.sessions: dict[str, Session] = {}
        self.alarm_db = AlarmDB(hub.settings.data_dir / "alarms.sqlite")

    def _config(
        self, sid: str, path: str | None, model_ids: list[str], fs: float
    ) -> PipelineConfig:
        s = self.hub.settings
        models = tuple((m.id, m.document) for m in self.hub.models.check_ids(model_ids))
        return PipelineConfig(
            session_id=sid,
            source_path=path,
            models=models,
            sample_rate_hz=fs,
            block_s=s.block_s,
            fast_block_s=max(s.block_s, 30.0),
            tracking_window_s=s.tracking_window_s,
            tracking_step_s=s.tracking_step_s,
        )

    def _check_room(self) -> None:
        if len(self.sessions) >= self.hub.settings.max_sessions:
            raise LimitError(
                f"this server already runs {len(self.sessions)} sessions "
                "(MODESCOPE_MAX_SESSIONS); delete one first"
            )

    async def create_replay(
        self,
        recording: str,
        model_ids: list[str],
        *,
        speed: float = 1.0,
        loop: bool = False,
        start_s: float = 0.0,
        sid: str | None = None,
        thresholds: Thresholds | None = None,
    ) -> Session:
        """Start a replay of ``recording`` through the models ``model_ids``."""
        self._check_room()
        path = self.hub.recordings.path(recording)
        sid = sid or uuid.uuid4().hex[:12]
        if sid in self.sessions:
            raise ConflictError(f"session {sid} exists")
        cfg = self._config(sid, str(path), model_ids, 0.0)
        th = thresholds or Thresholds(reference_period_s=self.hub.settings.reference_period_s)
        sess = Session(
            sid=sid,
            kind="replay",
            cfg=cfg,
            settings=self.hub.settings,
            clock=self.hub.clock,
            alarm_db=self.alarm_db,
            recording=recording,
            model_ids=model_ids,
            speed=speed,
            loop=loop,
            start_s=start_s,
            thresholds=th,
        )
        self.sessions[sid] = sess
        await sess.start()
        await sess.ready.wait()
        if sess.state == "failed":
            await self.delete(sid)
            raise InvalidInputError(sess.detail or "the session could not start")
        return sess

    async def live(self, suspension: str, sample_rate_hz: float, signals: list[str]) -> Session:
        """Return the live session of ``suspension`` (created on the first ingest frame)."""
        sid = f"live-{suspension}"
        if sid in self.sessions:
            return self.sessions[sid]
        self._check_room()
        ids = [
            m["id"]
            for m in self.hub.models.list()
            if m.get("suspension") == suspension
            and set(m.get("inputs", [])) | set(m.get("outputs", [])) <= set(signals)
            and abs(float(m.get("sample_rate_hz", sample_rate_hz)) - sample_rate_hz) < 1e-6
        ]
        cfg = dataclasses.replace(
            self._config(sid, None, ids, sample_rate_hz), extra={"suspension": suspension}
        )
        sess = Session(
            sid=sid,
            kind="live",
            cfg=cfg,
            settings=self.hub.settings,
            clock=self.hub.clock,
            alarm_db=self.alarm_db,
            recording=None,
            model_ids=ids,
            speed=1.0,
            loop=False,
            thresholds=Thresholds(reference_period_s=self.hub.settings.reference_period_s),
        )
        self.sessions[sid] = sess
        await sess.start()
        await sess.ready.wait()
        if sess.state == "failed":
            await self.delete(sid)
            raise InvalidInputError(sess.detail or "the live session could not start")
        return sess

    def get(self, sid: str) -> Session:
        """Return a running session; NotFoundError when unknown."""
        s = self.sessions.get(sid)
        if s is None:
            raise NotFoundError(f"no session with id {sid!r}")
        return s

    async def delete(self, sid: str) -> None:
        """Stop and forget a session."""
        s = self.sessions.pop(sid, None)
        if s is None:
            raise NotFoundError(f"no session with id {sid!r}")
        await s.stop()

    async def close(self) -> None:
        """Stop every session."""
        for sid in list(self.sessions):
            with contextlib.suppress(Exception):
                await self.delete(sid)
        self.alarm_db.close()
