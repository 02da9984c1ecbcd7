"""The body of ``GET /api/sessions/{id}/alarm-stats`` (alarm-system performance)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from .messages import AlarmInfo

__all__ = ["AlarmStats", "BadActor"]


class BadActor(BaseModel):
    """One alarm key (model, mode, kind) with its alarms and pending episodes."""

    model_config = ConfigDict(frozen=True)

    model: str
    mode: int | None = Field(description="The mode's index; null for a model-wide alarm.")
    kind: str
    count: int = Field(description="How many times it fired (alarm rows that fired).")
    episodes: int = Field(description="How many times it went pending, fired or not.")


class AlarmStats(BaseModel):
    """Alarm rates and the alarms that make an alarm system unmanageable (EEMUA 191).

    An alarm is a row that fired; pending episodes that resolved without firing are
    counted in ``episodes``. Times are session time the session has seen data for, every
    pass of a looping replay added.
    """

    model_config = ConfigDict(frozen=True, ser_json_inf_nan="null")

    session: str
    observed_s: float = Field(description="Session time with data, s (every pass).")
    alarms: int = Field(description="Alarms that fired.")
    per_hour: float = Field(description="Alarms per hour of session time.")
    per_10min_mean: float = Field(description="Mean alarms per 10 min of session time.")
    per_10min_peak: int = Field(description="Most alarms fired in one 10 min bin.")
    episodes: int = Field(description="Pending episodes, those that fired included.")
    chattering: list[AlarmInfo] = Field(
        description="Alarms marked chattering (fired and cleared 3 times within 10 min)."
    )
    stale: list[AlarmInfo] = Field(description="Alarms firing for more than 24 h.")
    bad_actors: list[BadActor] = Field(
        description="The keys that fired most (then had most pending episodes), at most 5."
    )
