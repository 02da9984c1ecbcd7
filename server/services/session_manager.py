"""The running sessions of one server: creation (replay or live), lookup, deletion."""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import uuid

from ..settings import Settings
from .alarms import AlarmDB, Thresholds
from .clock import Clock
from .errors import ConflictError, InvalidInputError, LimitError, NotFoundError
from .live import live_models
from .models import ModelStore
from .pipeline import PipelineConfig
from .recordings import RecordingStore
from .sessions import Session
from .worker import WorkerPool

__all__ = ["SessionManager"]


class SessionManager:
    """Every running session, bounded by ``max_sessions``.

    Its dependencies are passed in: the settings, the clock, the model store (documents
    of the models a session runs) and the recording store (the files it replays).
    """

    def __init__(
        self,
        *,
        settings: Settings,
        clock: Clock,
        models: ModelStore,
        recordings: RecordingStore,
    ) -> None:
        self.settings = settings
        self.clock = clock
        self.models = models
        self.recordings = recordings
        self.sessions: dict[str, Session] = {}
        self.alarm_db = AlarmDB(settings.data_dir / "alarms.sqlite")
        self.pool = WorkerPool(mode=settings.worker, size=settings.worker_processes)

    def prestart(self) -> None:
        """Start the worker processes before the first session needs one."""
        self.pool.prestart()

    def _config(
        self, sid: str, path: str | None, model_ids: list[str], fs: float
    ) -> PipelineConfig:
        s = self.settings
        models = tuple((m.id, m.document) for m in self.models.check_ids(model_ids))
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
        if len(self.sessions) >= self.settings.max_sessions:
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
        path = self.recordings.path(recording)
        sid = sid or uuid.uuid4().hex[:12]
        if sid in self.sessions:
            raise ConflictError(f"session {sid} exists")
        cfg = self._config(sid, str(path), model_ids, 0.0)
        th = thresholds or Thresholds(reference_period_s=self.settings.reference_period_s)
        sess = Session(
            sid=sid,
            kind="replay",
            cfg=cfg,
            settings=self.settings,
            clock=self.clock,
            alarm_db=self.alarm_db,
            pool=self.pool,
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
        # the store reads every model's file: 20 suspensions starting at once blocked the
        # event loop for seconds (ingest and dashboard handshakes timed out) when it ran here
        summaries = await asyncio.to_thread(self.models.list)
        if sid in self.sessions:  # another frame of this suspension started it meanwhile
            return self.sessions[sid]
        self._check_room()
        ids = live_models(summaries, suspension, signals, sample_rate_hz)
        cfg = dataclasses.replace(
            self._config(sid, None, ids, sample_rate_hz), extra={"suspension": suspension}
        )
        sess = Session(
            sid=sid,
            kind="live",
            cfg=cfg,
            settings=self.settings,
            clock=self.clock,
            alarm_db=self.alarm_db,
            pool=self.pool,
            recording=None,
            model_ids=ids,
            speed=1.0,
            loop=False,
            thresholds=Thresholds(reference_period_s=self.settings.reference_period_s),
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
        self.pool.close()
