"""REST request and response bodies (CONTRACT section 3), as pydantic models.

They give the OpenAPI schema its shapes; summaries allow extra keys so the numerics can
add fields without a server change.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from .messages import AlarmInfo, TrendPoint

__all__ = [
    "AckRequest",
    "AlarmInfo",
    "ControlRequest",
    "Health",
    "IdentificationRequest",
    "IdentificationStatus",
    "ModeEntry",
    "ModelDetail",
    "ModelSummary",
    "RecordingSummary",
    "SessionRequest",
    "SessionState",
    "ShelveRequest",
    "Trends",
]


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow", ser_json_inf_nan="null")


class Health(_Open):
    """``GET /api/health``."""

    status: Literal["ok"] = "ok"
    version: str
    demo: dict[str, Any] = Field(default_factory=dict, description="Demo state and progress.")
    sessions: int = 0
    observer_features: list[str] = Field(default_factory=list)


class ModeEntry(_Open):
    """One mode of a model summary."""

    index: int
    frequency_hz: float
    damping_ratio: float


class ModelSummary(_Open):
    """What ``POST /api/models`` answers and ``GET /api/models`` lists."""

    id: str
    order: int
    modes: list[ModeEntry]
    hankel_singular_values: list[float]
    observable: bool
    name: str = ""
    suspension: str = ""


class ModelDetail(_Open):
    """``GET /api/models/{id}``: the document and its summary."""

    id: str
    document: dict[str, Any]
    summary: ModelSummary


class RecordingSummary(_Open):
    """A stored recording."""

    id: str
    suspension: str
    duration_s: float
    sample_rate_hz: float
    signals: list[str]
    name: str = ""
    demo: bool = False


class IdentificationRequest(BaseModel):
    """``POST /api/identifications``."""

    model_config = ConfigDict(extra="forbid")

    recordings: list[str] = Field(min_length=1)
    inputs: list[str] | None = Field(None, description="Default: every coil signal present.")
    outputs: list[str] | None = Field(None, description="Default: every LVDT signal present.")
    order: int | None = Field(None, gt=0, description="null: chosen from the singular values.")
    name: str | None = None


class IdentificationStatus(_Open):
    """``GET /api/identifications/{id}``."""

    id: str
    state: Literal["queued", "running", "done", "failed", "cancelled"]
    progress: float = Field(ge=0, le=1)
    model: str | None = None
    error: str | None = None


class SessionRequest(BaseModel):
    """``POST /api/sessions``."""

    model_config = ConfigDict(extra="forbid")

    recording: str
    models: list[str] = Field(default_factory=list)
    speed: float = Field(1.0, ge=0, le=10000, description="1 = real time, 0 = fast as possible.")
    loop: bool = False
    start_s: float = Field(0.0, ge=0)


class SessionState(_Open):
    """``GET /api/sessions/{id}``."""

    id: str
    state: Literal["starting", "playing", "paused", "finished", "failed", "live"]
    kind: Literal["replay", "live"]
    position_s: float
    duration_s: float | None
    speed: float
    recording: str | None = None
    suspension: str = ""
    models: list[str] = Field(default_factory=list)
    loop: bool = False
    worker_restarts: int = 0
    clients: int = 0
    detail: str | None = None


class ControlRequest(BaseModel):
    """``POST /api/sessions/{id}/control``."""

    model_config = ConfigDict(extra="forbid")

    action: Literal["play", "pause", "seek", "speed"]
    position_s: float | None = Field(None, ge=0)
    speed: float | None = Field(None, ge=0, le=10000)


class AckRequest(BaseModel):
    """``POST /api/sessions/{id}/alarms/{alarm}/ack`` (body optional)."""

    model_config = ConfigDict(extra="forbid")

    author: str = "operator"
    reason: str = ""


class ShelveRequest(BaseModel):
    """``POST /api/sessions/{id}/alarms/{alarm}/shelve``."""

    model_config = ConfigDict(extra="forbid")

    author: str = Field(min_length=1)
    reason: str = Field(min_length=1)
    duration_s: float = Field(gt=0, le=7 * 86400, description="Shelved for this session time.")


class Trends(_Open):
    """``GET /api/sessions/{id}/trends``: ``series name -> [points]`` per resolution."""

    session: str
    resolution: Literal["1s", "1m"]
    series: dict[str, list[TrendPoint]]
