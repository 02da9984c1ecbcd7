"""The hub: every service of one running server, built from its settings.

Each service gets the others it needs as explicit arguments; the hub only builds them,
starts and stops them, and answers the questions that span several (health, alarms of a
stopped session).
"""

from __future__ import annotations

from importlib import metadata
from typing import Any

from ..messages import AlarmInfo
from ..settings import Settings
from .clock import Clock, SystemClock
from .controller import ControllerStore
from .demo import DemoRunner
from .errors import NotFoundError
from .identify import IdentificationManager
from .models import ModelStore
from .recordings import RecordingStore
from .references import ReferenceStore
from .session_manager import SessionManager

__all__ = ["Hub"]


class Hub:
    """Model store, recording store, identification jobs, sessions, alarms, demo."""

    def __init__(self, settings: Settings, *, clock: Clock | None = None) -> None:
        self.settings = settings
        self.clock: Clock = clock or SystemClock()
        root = settings.data_dir
        root.mkdir(parents=True, exist_ok=True)
        self.models = ModelStore(root / "models", max_order=settings.max_model_order)
        self.recordings = RecordingStore(
            root / "recordings", max_upload_bytes=settings.max_upload_bytes
        )
        self.references = ReferenceStore(root / "references")
        self.controllers = ControllerStore()
        self.sessions = SessionManager(
            settings=settings, clock=self.clock, models=self.models, recordings=self.recordings
        )
        self.identifications = IdentificationManager(
            settings=settings, recordings=self.recordings, models=self.models
        )
        self.demo = DemoRunner(
            settings=settings,
            sessions=self.sessions,
            recordings=self.recordings,
            models=self.models,
        )

    async def start(self) -> None:
        """Start background services (called by the app's lifespan)."""
        self.sessions.prestart()
        if self.settings.demo:
            self.demo.start()

    async def stop(self) -> None:
        """Stop sessions and workers."""
        await self.demo.stop()
        await self.identifications.close()
        await self.sessions.close()

    def alarm_list(self, session_id: str) -> list[AlarmInfo]:
        """Alarms of a running session, or the persisted ones of a stopped session."""
        if session_id in self.sessions.sessions:
            return self.sessions.get(session_id).alarms.list()
        stored = self.sessions.alarm_db.load(session_id)
        if not stored:
            raise NotFoundError(f"no session with id {session_id!r}")
        return stored

    def health(self) -> dict[str, Any]:
        """Return the body of ``GET /api/health``."""
        try:
            version = metadata.version("modescope")
        except metadata.PackageNotFoundError:
            version = "0"
        return {
            "status": "ok",
            "version": version,
            "demo": dict(self.demo.state),
            "sessions": len(self.sessions.sessions),
        }
