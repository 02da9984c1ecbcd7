"""Websocket messages of ``WS /ws/sessions/{id}``: pydantic models with a ``type`` tag.

Every frame is one JSON object with ``v`` (the message-format version, :data:`VERSION`),
``type``, ``seq`` (the session stream's sequence number, +1 per frame; a client that
sees a gap lost frames because it read too slowly, and a ``dropped`` frame, carrying the
``seq`` of the last lost frame, says how many), ``t`` (session time, s) and ``session``.
Frames are serialised with :func:`dump`, which writes ``null`` for NaN or
infinite numbers (browsers refuse a bare ``NaN``).

The JSON schema of :data:`Message` is pinned by ``tests/contract/messages.schema.json``.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    TypeAdapter,
    computed_field,
    model_validator,
)

from ._message_base import VERSION, Num, _Frame
from .messages_agreement import ModeAgreement
from .messages_status import STARTUP_PHASES, StartupPhase, StartupProgress, StatusMessage

__all__ = [
    "ISA_STATES",
    "STARTUP_PHASES",
    "VERSION",
    "AgreementMessage",
    "AlarmInfo",
    "AlarmMessage",
    "BodeMessage",
    "ComplexMatrix",
    "DroppedMessage",
    "HealthMessage",
    "HsvMessage",
    "IsaState",
    "Message",
    "ModeSample",
    "ModesMessage",
    "StartupPhase",
    "StartupProgress",
    "StatusMessage",
    "TrendMessage",
    "TrendPoint",
    "dump",
    "isa_state",
    "message_adapter",
    "message_schema",
]


class ModeSample(BaseModel):
    """One mode of one model at time ``t``."""

    model_config = ConfigDict(frozen=True, ser_json_inf_nan="null")

    index: int
    reference_frequency_hz: float
    reference_damping_ratio: float
    amplitude: Num = Field(None, description="RMS of the modal position state over the block.")
    velocity_amplitude: Num = Field(None, description="RMS of the modal velocity state.")
    frequency_hz: Num = Field(None, description="Tracked frequency, null until known.")
    frequency_sigma_hz: Num = None
    damping_ratio: Num = None
    damping_sigma: Num = None
    drift_sigma: Num = Field(None, description="(tracked - reference) / uncertainty.")
    frequency_limits_hz: dict[str, list[float]] | None = Field(
        None,
        description='Alarm set limits, {"MINOR": [lo, hi], "MAJOR": [lo, hi]}, once calibrated.',
    )
    damping_limits: dict[str, list[float]] | None = Field(
        None, description="Alarm set limits of the damping ratio, like frequency_limits_hz."
    )
    tracked: bool = Field(
        True,
        description="Whether the tracker follows this mode (false: its estimates, if any, are "
        "not trusted and it raises no drift alarm; untracked_reason says why).",
    )
    untracked_reason: str | None = Field(
        None, description="Why the mode is not tracked, a sentence; null when tracked."
    )
    tracking_state: Literal["warming_up", "tracked", "untracked"] = Field(
        "tracked",
        description="warming_up: the mode's tracking window is still filling (no estimate yet, "
        "tracked is false); tracked; untracked (untracked_reason says why).",
    )
    warmup_left_s: Num = Field(
        None,
        description="While warming_up: session seconds until the first tracked estimate "
        "(about); null otherwise or when unknown.",
    )
    method: Literal["whittle", "arx"] | None = Field(
        None,
        description="How the latest estimate was made: whittle = outputs only (a maximum-"
        "likelihood fit of the modal coordinate's spectrum, the mode as operated); arx = "
        "the coil signals fitted as known drives. Null before the first estimate.",
    )
    outputs_only_reason: str | None = Field(
        None,
        description="Why the latest estimate used the outputs alone (no coil signals, "
        "constant ones, or the closed loops' corrections), a sentence; null for arx.",
    )
    estimate_reason: str | None = Field(
        None,
        description="Why the latest window gave no estimate, a sentence; null when it did.",
    )


class ModesMessage(_Frame):
    """Per model and mode: state-estimate amplitudes and tracked frequency and damping."""

    type: Literal["modes"] = "modes"
    model: str
    modes: list[ModeSample]


class ComplexMatrix(BaseModel):
    """A complex array as two nested lists of the same shape."""

    model_config = ConfigDict(frozen=True, ser_json_inf_nan="null")

    re: list[Any]
    im: list[Any]


class BodeMessage(_Frame):
    """Model and measured transfer-function matrices, ``(n_outputs, n_inputs, n_freq)``."""

    type: Literal["bode"] = "bode"
    model: str
    freq_hz: list[float]
    inputs: list[str]
    outputs: list[str]
    model_response: ComplexMatrix
    measured_response: ComplexMatrix | None = None
    coherence: list[Any] | None = None
    modal_response: ComplexMatrix | None = Field(
        None, description="From each input to each estimated modal state, (n_states, m, n_freq)."
    )


class HsvMessage(_Frame):
    """Hankel singular values of a model, largest first."""

    type: Literal["hsv"] = "hsv"
    model: str
    values: list[float]


IsaState = Literal[
    "normal",
    "pending",
    "firing_unacknowledged",
    "firing_acknowledged",
    "cleared_unacknowledged",
    "shelved",
    "suppressed",
]
"""An alarm's state as the operator sees it (ISA-18.2 section 6.3, EEMUA 191 section 5)."""

ISA_STATES: tuple[IsaState, ...] = (
    "firing_unacknowledged",
    "firing_acknowledged",
    "pending",
    "cleared_unacknowledged",
    "shelved",
    "suppressed",
    "normal",
)
"""The ISA states in the order the active list shows them (``normal`` is not active)."""


def _utc(text: str | None) -> datetime | None:
    return None if text is None else datetime.fromisoformat(text)


def isa_state(
    *,
    state: str,
    fired_s: float | None,
    acknowledged: bool,
    shelved_until_utc: str | None,
    suppressed_by: str | None,
    now: datetime,
) -> IsaState:
    """Return the ISA-18.2 state of an alarm at wall-clock time ``now`` (the one place).

    Resolved and acknowledged (or never fired) is ``normal``; a shelve in force (its
    wall-clock expiry after ``now``) outranks a suppression by design (a per-mode alarm of a
    model whose observer health or data is in alarm), which outranks the lifecycle:
    ``pending`` (the delay-on timer), firing acknowledged or not, cleared and not yet
    acknowledged (ISA-18.2 "return to normal unacknowledged").
    """
    if state == "resolved" and (fired_s is None or acknowledged):
        return "normal"
    until = _utc(shelved_until_utc)
    if until is not None and until > now:
        return "shelved"
    if suppressed_by is not None:
        return "suppressed"
    if state == "pending":
        return "pending"
    if state == "firing":
        return "firing_acknowledged" if acknowledged else "firing_unacknowledged"
    return "cleared_unacknowledged"


class AlarmInfo(BaseModel):
    """An alarm as ``GET /api/sessions/{id}/alarms`` lists it."""

    model_config = ConfigDict(frozen=True, ser_json_inf_nan="null")

    id: str
    model: str
    mode: int | None
    kind: Literal["frequency", "damping", "observer_health", "no_data", "sensor_disagreement"]
    state: Literal["pending", "firing", "resolved"]
    severity: Literal["NO_ALARM", "MINOR", "MAJOR", "INVALID"]
    since_s: float
    fired_s: Num
    value: Num
    reference: Num
    acknowledged: bool = False
    acknowledged_by: str | None = None
    ack_reason: str | None = Field(None, description="Why the operator acknowledged it.")
    acknowledged_utc: str | None = Field(
        None, description="UTC wall-clock time (ISO 8601) it was acknowledged."
    )
    shelved_until_s: Num = Field(
        None,
        description="Not written any more (a shelve counts in wall-clock time, "
        "shelved_until_utc); null.",
    )
    shelved_until_utc: str | None = Field(
        None,
        description="UTC wall-clock time (ISO 8601) the shelve ends: shelves count in "
        "wall-clock time, for replays too.",
    )
    shelved_until_replay_s: Num = Field(
        None,
        description="Replays: the session time the shelve ends at, at the speed it was set "
        "at; null when that is past the recording's end (or the replay runs at max speed).",
    )
    shelved_by: str | None = None
    shelve_reason: str | None = None
    suppressed_by: str | None = Field(
        None,
        description="The model-wide alarm (observer health, no data) that suppresses this "
        "per-mode alarm while it is active.",
    )
    message: str = ""
    episodes: int = Field(
        1,
        description="How many times this alarm went pending: episodes that resolved without "
        "firing are counted here, not given rows of their own (EEMUA 191, ISA-18.2).",
    )
    chattering: bool = Field(
        False,
        description="It fired and cleared 3 times within 10 min: it stays firing (latched) "
        "until acknowledged.",
    )
    pass_number: int = Field(
        1,
        description="Which pass over the data raised it: a looping replay (the demo) or a "
        "restarted session starts a new pass, and session time starts again.",
    )
    since_utc: str | None = Field(
        None, description="UTC wall-clock time (ISO 8601) the current state began."
    )
    raised_s: Num = Field(
        None,
        description="Session time of its pass (pass_number) the alarm was first raised: "
        "kept when the alarm changes state or a loop closes it (since_s moves).",
    )

    @model_validator(mode="after")
    def _first_time(self) -> AlarmInfo:
        if self.raised_s is None:  # a new alarm: raised now (copies keep the first time)
            object.__setattr__(self, "raised_s", self.since_s)
        return self

    @computed_field(  # type: ignore[prop-decorator]
        description="The ISA-18.2 state at the time it is sent (see isa_state)."
    )
    @property
    def isa_state(self) -> IsaState:
        """The ISA-18.2 state now (wall clock: a shelve ends on time with no event)."""
        return isa_state(
            state=self.state,
            fired_s=self.fired_s,
            acknowledged=self.acknowledged,
            shelved_until_utc=self.shelved_until_utc,
            suppressed_by=self.suppressed_by,
            now=datetime.now(UTC),
        )


class AgreementMessage(_Frame):
    """Per mode matched between an LVDT and an accelerometer model: whether they agree."""

    type: Literal["agreement"] = "agreement"
    model: str = Field(description='The pair, "<lvdt model>+<accelerometer model>".')
    lvdt_model: str
    acc_model: str
    k_sigma: float = Field(description="Beyond this many sigmas a quantity disagrees.")
    modes: list[ModeAgreement]


class AlarmMessage(_Frame):
    """An alarm's new state."""

    type: Literal["alarm"] = "alarm"
    alarm: AlarmInfo


class TrendPoint(BaseModel):
    """One trend bin: ``[t_s, min, mean, max]`` of one series."""

    model_config = ConfigDict(frozen=True, ser_json_inf_nan="null")

    t_s: float
    min: Num
    mean: Num
    max: Num
    n: int = 0


class TrendMessage(_Frame):
    """Closed trend bins (``1s`` or ``1m``) of named series since the previous frame."""

    type: Literal["trend"] = "trend"
    resolution: Literal["1s", "1m"]
    series: dict[str, list[TrendPoint]]


class HealthMessage(_Frame):
    """Observer health over the last block: NIS and innovation whiteness."""

    type: Literal["health"] = "health"
    model: str
    nis: Num = Field(None, description="Mean normalised innovation squared (expect n_outputs).")
    nis_expected: float
    nis_bounds: list[float] = Field(default_factory=list, description="95 % band of the mean.")
    whiteness: Num = Field(None, description="Largest normalised innovation autocorrelation.")
    whiteness_bound: Num = None
    ok: bool = True


class DroppedMessage(_Frame):
    """Frames ``first_seq``..``last_seq`` (``count``) were lost: the client read too slowly."""

    type: Literal["dropped"] = "dropped"
    count: int
    first_seq: int
    last_seq: int


Message = Annotated[
    StatusMessage
    | ModesMessage
    | BodeMessage
    | HsvMessage
    | AlarmMessage
    | AgreementMessage
    | TrendMessage
    | HealthMessage
    | DroppedMessage,
    Field(discriminator="type"),
]

message_adapter: TypeAdapter[Message] = TypeAdapter(Message)


def dump(message: BaseModel) -> str:
    """Serialise one frame to JSON text (NaN and infinities become ``null``)."""
    return message.model_dump_json()


def message_schema() -> dict[str, Any]:
    """Return the JSON schema of every websocket message (the pinned contract)."""
    return message_adapter.json_schema()
