"""The alarm lifecycle (Grafana's): an enum, a transition table and a pure :func:`step`.

``pending`` when a score crosses the set threshold, ``firing`` when it stays above for
the hold time, ``resolved`` when it stays below the (lower) clear threshold for the hold
time; a pending alarm that falls back below clear is resolved without having fired
(``fired_s`` null). Between clear and set nothing changes (hysteresis), except that a
firing alarm above set takes the reading's severity.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum, StrEnum
from typing import Literal

from ...messages import AlarmInfo

__all__ = ["TRANSITIONS", "AlarmKey", "AlarmState", "Level", "Reading", "Slot", "step"]

Kind = Literal["frequency", "damping", "observer_health", "no_data"]


class AlarmState(StrEnum):
    """An alarm's state (``resolved`` also stands for "no alarm open")."""

    PENDING = "pending"
    FIRING = "firing"
    RESOLVED = "resolved"


class Level(Enum):
    """Where a score lies against the thresholds (see :func:`_level` for the order)."""

    BELOW = "below clear"
    BETWEEN = "between clear and set"
    ABOVE = "above set"


#: (state, level, held) -> the next state; a combination absent here changes nothing.
#: ``held``: pending for the hold time (pending), below clear for the hold time (firing).
TRANSITIONS: dict[tuple[AlarmState, Level, bool], AlarmState] = {
    (AlarmState.RESOLVED, Level.ABOVE, False): AlarmState.PENDING,
    (AlarmState.RESOLVED, Level.ABOVE, True): AlarmState.PENDING,
    (AlarmState.PENDING, Level.BELOW, False): AlarmState.RESOLVED,
    (AlarmState.PENDING, Level.BELOW, True): AlarmState.RESOLVED,
    (AlarmState.PENDING, Level.ABOVE, True): AlarmState.FIRING,
    (AlarmState.FIRING, Level.BELOW, True): AlarmState.RESOLVED,
}


@dataclass(frozen=True)
class AlarmKey:
    """What an alarm is about: a model's mode and quantity (mode None: the whole model)."""

    model: str
    mode: int | None
    kind: Kind


@dataclass(frozen=True)
class Reading:
    """One detector's verdict on one input: a score against its thresholds."""

    score: float
    set_at: float
    clear_at: float
    severity: Literal["MINOR", "MAJOR", "INVALID"]
    value: float
    reference: float
    message: str
    hold_s: float


@dataclass(frozen=True)
class Slot:
    """The lifecycle's memory for one key: its current alarm, since when it is below clear."""

    alarm: AlarmInfo | None = None
    below_since: float | None = None

    @property
    def state(self) -> AlarmState:
        """The state the table is read in (no alarm yet counts as resolved)."""
        return AlarmState.RESOLVED if self.alarm is None else AlarmState(self.alarm.state)


def _level(r: Reading, state: AlarmState) -> Level:
    """Classify a score; an open alarm asks "below clear?" first, a closed one "above set?".

    The order matters only for thresholds with clear above set (a test's ``set_sigma=0``):
    then every reading opens an alarm that the next one resolves.
    """
    if state is AlarmState.RESOLVED and r.score > r.set_at:
        return Level.ABOVE
    if r.score < r.clear_at:
        return Level.BELOW
    return Level.ABOVE if r.score > r.set_at else Level.BETWEEN


def step(
    slot: Slot,
    r: Reading,
    t: float,
    *,
    key: AlarmKey,
    pass_number: int,
    new_id: Callable[[], str],
    now_utc: Callable[[], str],
) -> tuple[Slot, AlarmInfo | None]:
    """Apply one reading at session time ``t``; return the new slot and the changed alarm.

    ``new_id`` names a new alarm and ``now_utc`` stamps a new state's wall time; both are
    called only when needed. A shelve whose time is over is lifted with the next change.
    """
    state = slot.state
    level = _level(r, state)
    a = slot.alarm
    below_since = slot.below_since
    if state is AlarmState.PENDING:
        held = a is not None and t - a.since_s >= r.hold_s
    elif state is AlarmState.FIRING:
        # the hold below clear counts from the first estimate below it
        below_since = (t if below_since is None else below_since) if level is Level.BELOW else None
        held = below_since is not None and t - below_since >= r.hold_s
    else:
        held = False
    new = TRANSITIONS.get((state, level, held), state)
    val = r.value if math.isfinite(r.value) else None
    changed: AlarmInfo | None = None
    if state is AlarmState.RESOLVED and new is AlarmState.PENDING:
        below_since = None
        changed = AlarmInfo(
            id=new_id(),
            model=key.model,
            mode=key.mode,
            kind=key.kind,
            state="pending",
            severity=r.severity,
            since_s=t,
            fired_s=None,
            value=val,
            reference=r.reference,
            message=r.message,
            pass_number=pass_number,
        )
    elif a is not None and new is AlarmState.RESOLVED and state is not AlarmState.RESOLVED:
        changed = a.model_copy(update={"state": "resolved", "since_s": t, "value": val})
    elif a is not None and new is AlarmState.FIRING and state is AlarmState.PENDING:
        changed = a.model_copy(
            update={
                "state": "firing",
                "since_s": t,
                "fired_s": t,
                "value": val,
                "severity": r.severity,
                "message": r.message,
            }
        )
    elif (
        a is not None and state is AlarmState.FIRING and level is Level.ABOVE
    ) and r.severity != a.severity:
        changed = a.model_copy(update={"severity": r.severity, "value": val, "message": r.message})
    if changed is None:
        return Slot(a, below_since), None
    if a is None or changed.id != a.id or changed.since_s != a.since_s:
        changed = changed.model_copy(update={"since_utc": now_utc()})
    if changed.shelved_until_s is not None and t >= changed.shelved_until_s:
        changed = changed.model_copy(
            update={"shelved_until_s": None, "shelved_by": None, "shelve_reason": None}
        )
    return Slot(changed, below_since), changed
