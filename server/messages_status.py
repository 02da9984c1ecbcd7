"""The ``status`` frame of :mod:`server.messages` and the start-up progress it carries."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from ._message_base import Num, _Frame

__all__ = ["STARTUP_PHASES", "StartupPhase", "StartupProgress", "StatusMessage"]

StartupPhase = Literal["worker", "observers", "warmup", "running"]
"""Where a session's start is: its worker starting, its observers being built, its
tracking windows filling until the first tracked estimate, or running."""

STARTUP_PHASES: tuple[StartupPhase, ...] = ("worker", "observers", "warmup", "running")


class StartupProgress(BaseModel):
    """How far a session's start has come, as the server knows it."""

    model_config = ConfigDict(frozen=True, ser_json_inf_nan="null")

    phase: StartupPhase
    fraction: float = Field(
        ge=0.0,
        le=1.0,
        description="Share of the whole start done: worker and observers the first fifth, "
        "the warm-up (session time of data in the tracking windows) the rest.",
    )
    detail: str = Field(description="The phase in words, for the dashboard's progress pill.")


class StatusMessage(_Frame):
    """The session's state; sent on connect, on every change and once per second."""

    type: Literal["status"] = "status"
    state: Literal["starting", "playing", "paused", "finished", "failed", "live"]
    position_s: float
    duration_s: Num
    speed: float
    kind: Literal["replay", "live"] = "replay"
    recording: str | None = None
    suspension: str = ""
    models: list[str] = Field(default_factory=list)
    loop: bool = False
    worker_restarts: int = 0
    detail: str | None = None
    startup: StartupProgress | None = Field(
        None, description="The start-up phase (null only in frames of older servers)."
    )
