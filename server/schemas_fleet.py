"""``GET /api/fleet``: one entry per suspension, what a control room's overview shows."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "FleetAlarmCounts",
    "FleetMember",
    "FleetMode",
    "FleetModel",
    "FleetObserver",
    "FleetResponse",
    "FleetSession",
]

ModeState = Literal["tracked", "drifting", "alarmed", "warming_up", "untracked"]
MemberStatus = Literal["alarm", "drifting", "ok", "stale", "no_data"]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, ser_json_inf_nan="null")


class FleetSession(_Frozen):
    """A running session of the suspension."""

    id: str
    kind: Literal["replay", "live"]
    state: str = Field(description="The session's state (playing, paused, live, ...).")
    recording: str | None = None
    position_s: float = Field(description="Session time of the last processed sample, s.")
    data_age_s: float | None = Field(
        description="Wall-clock seconds since the session last received (live) or "
        "processed (replay) a sample; null before its first."
    )


class FleetModel(_Frozen):
    """A stored model of the suspension."""

    id: str
    name: str = ""
    order: int | None = None
    sensors: str = Field("", description="The model's output signals, comma-separated.")


class FleetMode(_Frozen):
    """One mode of a model run by the suspension's primary session."""

    model: str
    index: int
    frequency_hz: float | None = Field(description="Tracked frequency (or the reference's).")
    state: ModeState = Field(
        description="alarmed: a drift alarm of this mode fires; drifting: one is pending or "
        "the tracked value is over 2 standard uncertainties off its reference; tracked; "
        "warming_up (its tracking window is filling); untracked."
    )
    severity: Literal["NO_ALARM", "MINOR", "MAJOR", "INVALID"] = "NO_ALARM"


class FleetObserver(_Frozen):
    """The observer health of one model over the last block (normalised innovations)."""

    model: str
    ok: bool
    nis: float | None = Field(description="Mean normalised innovation squared.")
    nis_expected: float


class FleetAlarmCounts(_Frozen):
    """Alarms of the primary session that fire now (not shelved, not suppressed)."""

    MAJOR: int = 0
    MINOR: int = 0
    INVALID: int = 0
    unacknowledged: int = Field(0, description="Active alarms not yet acknowledged.")


class FleetMember(_Frozen):
    """One suspension: its sessions, models, modes, alarms, observer health and data age."""

    suspension: str
    status: MemberStatus = Field(
        description="stale: no sample for more than stale_after_s; no_data: no running "
        "session; alarm: an alarm fires; drifting: a mode drifts; ok."
    )
    status_text: str = Field(description="The status as a sentence for the operator.")
    primary_session: str | None = Field(
        description="The session the tile opens: the live one, else the freshest replay."
    )
    sessions: list[FleetSession]
    models: list[FleetModel]
    recordings: int = Field(description="How many recordings of this suspension are stored.")
    modes: list[FleetMode]
    mode_counts: dict[str, int] = Field(description="How many modes are in each state.")
    alarms: FleetAlarmCounts
    observer_health: Literal["ok", "poor", "unknown"]
    observers: list[FleetObserver]
    data_age_s: float | None = Field(
        description="Seconds since the primary session's last sample (wall clock); null "
        "when it has none."
    )
    stale: bool


class FleetResponse(_Frozen):
    """``GET /api/fleet``."""

    stale_after_s: float = Field(description="Data older than this is stale, s.")
    members: list[FleetMember] = Field(description="One per suspension, by name.")
