"""REST request and response bodies (CONTRACT section 3), as pydantic models.

They give the OpenAPI schema its shapes; summaries allow extra keys so the numerics can
add fields without a server change. Request bodies are strict: the JSON types are the
schema's (``"speed": false`` is refused, not read as 0), and unknown keys are refused.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from .messages import AlarmInfo, StartupProgress, TrendPoint

__all__ = [
    "MODEL_DOCUMENT_SCHEMA",
    "AckRequest",
    "AlarmInfo",
    "CellScore",
    "ControlRequest",
    "ErrorBody",
    "Health",
    "IdentificationRequest",
    "IdentificationStatus",
    "ModeEntry",
    "ModelComparison",
    "ModelDetail",
    "ModelSummary",
    "RecordingSummary",
    "ReferenceCell",
    "ReferenceCellSummary",
    "ReferenceDetail",
    "ReferenceSummary",
    "SessionRequest",
    "SessionState",
    "ShelveRequest",
    "Trends",
    "errors",
]


class ErrorBody(BaseModel):
    """Every error answer: one sentence a user can act on (``server.handlers``)."""

    detail: str = Field(description="What is wrong, in words a user can act on.")


_ERROR_TEXT = {
    400: "The body is not valid JSON, or a multipart form lacks its field.",
    401: "A change without 'Authorization: Bearer <token>' (MODESCOPE_TOKEN is set).",
    404: "No such id.",
    409: "Clashes with the current state, or a configured limit is reached.",
    413: "The upload is above MODESCOPE_MAX_UPLOAD_BYTES.",
    415: "A content type or file type the endpoint does not take.",
    422: "Well-formed input that fails validation; the sentence names the culprit.",
}


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` of a route: each status with :class:`ErrorBody`.

    Give 422 wherever the route has parameters or a body, or FastAPI documents its own
    422 body (a list of errors), which is not what :mod:`server.handlers` answers.
    """
    return {c: {"model": ErrorBody, "description": _ERROR_TEXT[c]} for c in codes}


_MATRIX: dict[str, Any] = {
    "type": "array",
    "items": {"type": "array", "items": {"type": "number"}},
}

#: The JSON body of ``POST /api/models`` (CONTRACT section 2), as the observer reads it
#: (``observer.model_from_document``); shapes that do not fit one another, non-finite
#: entries, an unstable or unobservable model answer 422 naming the matrix.
MODEL_DOCUMENT_SCHEMA: dict[str, Any] = {
    "type": "object",
    "description": "A model document, CONTRACT section 2 (modescope.model/1): discrete "
    "time, predictor form x[k+1] = A x + B u + K e, y = C x + D u + e, cov(e) = "
    "noise_covariance; or process_noise and measurement_noise instead of K and "
    "noise_covariance (the server then solves the Riccati equation).",
    "required": ["sample_rate_hz", "A", "B", "C"],
    # null is absent, as the observer reads it; one of the two pairs must be given
    "anyOf": [
        {
            "required": [a, b],
            "properties": {a: _MATRIX, b: _MATRIX},
        }
        for a, b in (("K", "noise_covariance"), ("process_noise", "measurement_noise"))
    ],
    "properties": {
        "format": {"type": "string", "enum": ["modescope.model/1"]},
        "name": {"type": ["string", "null"]},
        "suspension": {"type": ["string", "null"]},
        "sample_rate_hz": {"type": "number", "exclusiveMinimum": 0},
        **{
            k: {
                "type": ["array", "null"],
                "items": {"type": "string", "minLength": 1},
                "uniqueItems": True,
                "description": text,
            }
            for k, text in (
                ("inputs", "One name per column of B."),
                ("outputs", "One name per row of C."),
            )
        },
        **{
            k: {"anyOf": [_MATRIX, {"type": "null"}], "description": text}
            for k, text in (
                ("D", "(p, m) feedthrough; zero when omitted."),
                ("K", "(n, p) predictor (Kalman) gain."),
                ("noise_covariance", "(p, p) innovation covariance."),
                ("process_noise", "(n, n) process noise covariance."),
                ("measurement_noise", "(p, p) measurement noise covariance."),
            )
        },
        **{
            k: {**_MATRIX, "description": text}
            for k, text in (
                ("A", "(n, n) state matrix; n at most the server's max_model_order."),
                ("B", "(n, m) input matrix."),
                ("C", "(p, n) output matrix."),
            )
        },
    },
}


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow", ser_json_inf_nan="null")


class Health(_Open):
    """``GET /api/health``."""

    status: Literal["ok"] = "ok"
    version: str
    demo: dict[str, Any] = Field(default_factory=dict, description="Demo state and progress.")
    sessions: int = 0
    max_upload_bytes: int = Field(
        description="The largest file POST /api/models, /api/recordings and /api/references "
        "take (MODESCOPE_MAX_UPLOAD_BYTES): the dashboard checks a file against it before "
        "sending it."
    )


class ModeEntry(_Open):
    """One mode of a model summary."""

    index: int
    frequency_hz: float
    damping_ratio: float
    is_real: bool = False


class ModelSummary(_Open):
    """What ``POST /api/models`` answers and ``GET /api/models`` lists.

    The fields of ``observer.summarize_model`` and, for an identified model, how its order
    was chosen (``singular_values``, ``order_reason``, ``identified_from``).
    """

    id: str
    order: int
    modes: list[ModeEntry]
    hankel_singular_values: list[float] = Field(
        description="Hankel singular values of the model, descending (balanced truncation)."
    )
    observable: bool
    name: str = ""
    suspension: str = ""
    sample_rate_hz: float
    n_inputs: int
    n_outputs: int
    inputs: list[str] = Field(description="One name per column of B, in the model's order.")
    outputs: list[str] = Field(description="One name per row of C.")
    stable: bool
    spectral_radius: float
    detectable: bool
    has_kalman_gain: bool
    observability_condition_number: float | None = None
    observer_spectral_radius: float | None = None
    warnings: list[str] = Field(default_factory=list)
    singular_values: list[float] | None = Field(
        None,
        description="Identified models: the subspace (N4SID) singular values the order was "
        "chosen from; not Hankel singular values.",
    )
    order_reason: str | None = Field(None, description="Identified models: why this order.")
    identified_from: list[str] | None = Field(
        None, description="Identified models: the recordings identified together."
    )


class ModelDetail(_Open):
    """``GET /api/models/{id}``: the document and its summary; uploads again as it is."""

    id: str
    document: dict[str, Any] = Field(
        description="The model document (CONTRACT section 2, modescope.model/1)."
    )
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


class ReferenceCellSummary(_Open):
    """One transfer function of a reference: output (response B) over input (excitation A)."""

    output: str
    input: str
    n_freq: int
    has_coherence: bool


class ReferenceSummary(_Open):
    """A stored diaggui (DTT XML) reference."""

    id: str
    name: str
    suspension: str
    cells: list[ReferenceCellSummary]
    unmapped_channels: list[str] = Field(
        default_factory=list, description="Channels of the file no signal of the map names."
    )


class ReferenceCell(_Open):
    """One measured transfer function, B/A, with its coherence when the file holds it."""

    output: str
    input: str
    channel_output: str
    channel_input: str
    freq_hz: list[float | None]
    re: list[float | None]
    im: list[float | None]
    coherence: list[float | None] | None


class ReferenceDetail(_Open):
    """``GET /api/references/{id}``."""

    summary: ReferenceSummary
    cells: list[ReferenceCell]


class CellScore(_Open):
    """A model against a reference on one cell, over the cell's coherent band."""

    output: str
    input: str
    n_freq: int = Field(description="Frequencies scored (in the coherent band).")
    f_min_hz: float
    f_max_hz: float
    magnitude_error_db: float = Field(
        description="Coherence-weighted RMS of 20 log10 |H_model / H_reference|, dB."
    )
    phase_error_deg: float = Field(
        description="Coherence-weighted RMS of the wrapped phase of H_model / H_reference, deg."
    )
    coherence: bool = Field(description="Whether the reference file gave the coherence.")


class ModelComparison(_Open):
    """``GET /api/models/{id}/compare?reference=``."""

    model: str
    reference: str
    coherence_threshold: float
    cells: list[CellScore]
    warnings: list[str] = Field(
        default_factory=list, description="What the comparison leaves out, in sentences."
    )


class IdentificationRequest(BaseModel):
    """``POST /api/identifications``."""

    model_config = ConfigDict(extra="forbid", strict=True)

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

    model_config = ConfigDict(extra="forbid", strict=True)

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
    startup: StartupProgress | None = Field(None, description="The start-up phase.")


class ControlRequest(BaseModel):
    """``POST /api/sessions/{id}/control``."""

    model_config = ConfigDict(extra="forbid", strict=True)

    action: Literal["play", "pause", "seek", "restart", "speed"] = Field(
        description="restart: from zero, playing, the open alarms closed (a new pass)."
    )
    position_s: float | None = Field(None, ge=0)
    speed: float | None = Field(None, ge=0, le=10000)


class AckRequest(BaseModel):
    """``POST /api/sessions/{id}/alarms/{alarm}/ack`` (body optional)."""

    model_config = ConfigDict(extra="forbid", strict=True)

    author: str = Field("operator", min_length=1, max_length=80, description="Who acknowledges.")
    reason: str = Field("", max_length=500, description="Why; stored and shown with the alarm.")


class ShelveRequest(BaseModel):
    """``POST /api/sessions/{id}/alarms/{alarm}/shelve``."""

    model_config = ConfigDict(extra="forbid", strict=True)

    author: str = Field(min_length=1, max_length=80)
    reason: str = Field(min_length=1, max_length=500)
    duration_s: float = Field(
        gt=0,
        le=7 * 86400,
        description="Shelved for this long in wall-clock time (replays too), up to 7 days.",
    )


class Trends(_Open):
    """``GET /api/sessions/{id}/trends``: ``series name -> [points]`` per resolution."""

    session: str
    resolution: Literal["1s", "1m"]
    series: dict[str, list[TrendPoint]]
