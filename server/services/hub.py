"""The hub: every service of one running server, built from its settings."""

from __future__ import annotations

from importlib import metadata
from typing import Any

import observer
import recordings

from .clock import Clock, SystemClock
from .demo import DemoRunner
from .identify import IdentificationManager
from .models import ModelStore
from .recordings import RecordingStore
from .references import ReferenceStore
from .sessions import SessionManager

__all__ = ["Hub"]

_FEATURES = (
    "n4sid",
    "modal_form",
    "KalmanObserver",
    "model_from_document",
    "summarize_model",
    "load_model_file",
)


class Hub:
    """Model store, recording store, identification jobs, sessions, alarms, demo."""

    def __init__(self, settings: Any, *, clock: Clock | None = None) -> None:
        self.settings = settings
        self.clock: Clock = clock or SystemClock()
        root = settings.data_dir
        root.mkdir(parents=True, exist_ok=True)
        self.models = ModelStore(root / "models", max_order=settings.max_model_order)
        self.recordings = RecordingStore(
            root / "recordings", max_upload_bytes=settings.max_upload_bytes
        )
        self.references = ReferenceStore(root / "references")
        self.sessions = SessionManager(self)
        self.identifications = IdentificationManager(self)
        self.demo = DemoRunner(self)

    async def start(self) -> None:
        """Start background services (called by the app's lifespan)."""
        if self.settings.demo:
            self.demo.start()

    async def stop(self) -> None:
        """Stop sessions and workers."""
        await self.demo.stop()
        await self.identifications.close()
        await self.sessions.close()

    def alarm_list(self, session_id: str) -> list[Any]:
        """Alarms of a running session, or the persisted ones of a stopped session."""
        if session_id in self.sessions.sessions:
            return self.sessions.get(session_id).alarms.list()
        stored = self.sessions.alarm_db.load(session_id)
        if not stored:
            from .errors import NotFoundError

            raise NotFoundError(f"no session with id {session_id!r}")
        return stored

    def health(self) -> dict[str, Any]:
        """Return the body of ``GET /api/health``."""
        try:
            version = metadata.version("modescope")
        except metadata.PackageNotFoundError:
            version = "0"
        feats = [f"observer.{n}" for n in _FEATURES if getattr(observer, n, None) is not None]
        feats += [
            f"recordings.{n}"
            for n in ("open_recording", "write_demo")
            if getattr(recordings, n, None) is not None
        ]
        return {
            "status": "ok",
            "version": version,
            "demo": dict(self.demo.state),
            "sessions": len(self.sessions.sessions),
            "observer_features": feats,
        }
