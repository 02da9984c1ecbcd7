"""The hub: every service of one running server, built from its settings."""

from __future__ import annotations

from importlib import metadata
from typing import Any

import observer
import recordings

from .clock import Clock, SystemClock
from .models import ModelStore
from .recordings import RecordingStore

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
        self.demo_state: dict[str, Any] = {"state": "off", "progress": 0.0, "detail": None}

    async def start(self) -> None:
        """Start background services (called by the app's lifespan)."""

    async def stop(self) -> None:
        """Stop sessions and workers."""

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
            "demo": dict(self.demo_state),
            "sessions": 0,
            "observer_features": feats,
        }
