"""The alarm lifecycle (Grafana's): an enum, a transition table and a pure :func:`step`.

``pending`` when a score crosses the set threshold, ``firing`` when it stays above for
the hold time, ``resolved`` when it stays below the (lower) clear threshold for the hold
time (the off-delay, ``Reading.off_hold_s`` when it differs from the on-delay); a pending
alarm that falls back below clear is resolved without having fired (``fired_s`` null).
Between clear and set nothing changes (hysteresis), except that a firing alarm above set
takes the reading's severity.

Alarm management after EEMUA 191 and ISA-18.2, on top of the table:

- **episodes, not rows**: a key whose last alarm of this pass never fired reuses that
  alarm when it goes pending again (``episodes`` counts them), so blips that resolve
  without firing do not grow the history by a row each;
- **chattering**: an alarm whose key fired and cleared :data:`CHATTER_CYCLES` times within
  :data:`CHATTER_WINDOW_S` is marked ``chattering`` and stays firing (latched) until it is
  acknowledged and its condition is clear; further episodes while latched count on it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import Enum, StrEnum
from typing import Literal

from ...messages import AlarmInfo

__all__ = [
    "CHATTER_CYCLES",
    "CHATTER_WINDOW_S",
    "TRANSITIONS",
    "AlarmKey",
    "AlarmState",
    "Level",
    "Reading",
    "Slot",
    "step",
]

#: fire/clear cycles of one key within :data:`CHATTER_WINDOW_S` that make it chattering
CHATTER_CYCLES = 3
#: the window of the chattering rule, s of session time (EEMUA 191: 3 in 10 min)
CHATTER_WINDOW_S = 600.0

Kind = Literal["frequency", "damping", "observer_health", "no_data", "sensor_disagreement"]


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
    off_hold_s: float | None = None

    @property
    def off_delay_s(self) -> float:
        """How long a firing alarm must stay below clear to resolve (default: ``hold_s``)."""
        return self.hold_s if self.off_hold_s is None else self.off_hold_s


@dataclass(frozen=True)
class Slot:
    """The lifecycle's memory for one key.

    ``alarm`` is its current alarm, ``below_since`` since when it is below clear;
    ``cycles`` the fire times of its recent fire/clear cycles (this pass);
    ``latched`` whether ``alarm`` is held firing by the chattering rule and ``active``
    whether, while latched, the condition itself is on.
    """

    alarm: AlarmInfo | None = None
    below_since: float | None = None
    cycles: tuple[float, ...] = ()
    latched: bool = False
    active: bool = False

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


def _value(r: Reading) -> float | None:
    return r.value if math.isfinite(r.value) else None


def _pending(
    a: AlarmInfo | None, r: Reading, t: float, key: AlarmKey, pass_number: int, new_id: str
) -> AlarmInfo:
    """Open an episode: the key's alarm again if it never fired this pass, else a new one."""
    if a is not None and a.fired_s is None and a.pass_number == pass_number:
        return a.model_copy(
            update={
                "state": "pending",
                "severity": r.severity,
                "since_s": t,
                "value": _value(r),
                "reference": r.reference,
                "message": r.message,
                "episodes": a.episodes + 1,
                "acknowledged": False,
                "acknowledged_by": None,
            }
        )
    return AlarmInfo(
        id=new_id,
        model=key.model,
        mode=key.mode,
        kind=key.kind,
        state="pending",
        severity=r.severity,
        since_s=t,
        fired_s=None,
        value=_value(r),
        reference=r.reference,
        message=r.message,
        pass_number=pass_number,
    )


def _clear(slot: Slot, a: AlarmInfo, r: Reading, t: float) -> tuple[Slot, AlarmInfo]:
    """Resolve a firing alarm whose condition has cleared, or latch it if it chatters."""
    fired = a.fired_s if a.fired_s is not None else t
    cycles = (*(f for f in slot.cycles if f >= t - CHATTER_WINDOW_S), fired)
    if len(cycles) < CHATTER_CYCLES or a.acknowledged:
        chattering = a.chattering or len(cycles) >= CHATTER_CYCLES
        done = a.model_copy(
            update={"state": "resolved", "since_s": t, "value": _value(r), "chattering": chattering}
        )
        return Slot(done, None, cycles), done
    note = (
        f" (chattering: fired and cleared {len(cycles)} times in "
        f"{CHATTER_WINDOW_S / 60:.0f} min; latched until acknowledged)"
    )
    held = a.model_copy(
        update={"chattering": True, "value": _value(r), "message": a.message + note}
    )
    return Slot(held, None, cycles, latched=True, active=False), held


def _latched(slot: Slot, r: Reading, t: float) -> tuple[Slot, AlarmInfo | None]:
    """Count new episodes on a latched alarm; resolve it once acknowledged and clear."""
    a = slot.alarm
    assert a is not None  # a latched slot always holds its alarm
    level = _level(r, AlarmState.FIRING)
    if level is Level.ABOVE:
        if slot.active:
            return Slot(a, None, slot.cycles, True, True), None
        again = a.model_copy(update={"episodes": a.episodes + 1, "value": _value(r)})
        return Slot(again, None, slot.cycles, True, True), again
    if level is Level.BETWEEN:
        return Slot(a, None, slot.cycles, True, slot.active), None
    below = t if slot.below_since is None else slot.below_since
    clear = not slot.active or t - below >= r.off_delay_s
    if clear and a.acknowledged:
        done = a.model_copy(update={"state": "resolved", "since_s": t, "value": _value(r)})
        return Slot(done, None, slot.cycles), done
    return Slot(a, below, slot.cycles, True, slot.active and not clear), None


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
    a = slot.alarm
    if slot.latched and a is not None and a.state == "firing":
        new_slot, changed = _latched(slot, r, t)
    else:
        new_slot, changed = _table(slot, r, t, key, pass_number, new_id)
    if changed is None:
        return new_slot, None
    if a is None or changed.id != a.id or changed.since_s != a.since_s:
        changed = changed.model_copy(update={"since_utc": now_utc()})
    return replace(new_slot, alarm=changed), changed


def _table(
    slot: Slot, r: Reading, t: float, key: AlarmKey, pass_number: int, new_id: Callable[[], str]
) -> tuple[Slot, AlarmInfo | None]:
    """One step of :data:`TRANSITIONS` (with the episode and chattering rules)."""
    state = slot.state
    level = _level(r, state)
    a = slot.alarm
    below_since = slot.below_since
    if state is AlarmState.PENDING:
        held = a is not None and t - a.since_s >= r.hold_s
    elif state is AlarmState.FIRING:
        # the hold below clear counts from the first estimate below it
        below_since = (t if below_since is None else below_since) if level is Level.BELOW else None
        held = below_since is not None and t - below_since >= r.off_delay_s
    else:
        held = False
    new = TRANSITIONS.get((state, level, held), state)
    if state is AlarmState.RESOLVED and new is AlarmState.PENDING:
        opened = _pending(a, r, t, key, pass_number, new_id())
        return Slot(opened, None, slot.cycles), opened
    if a is not None and new is AlarmState.RESOLVED and state is AlarmState.FIRING:
        return _clear(slot, a, r, t)
    changed: AlarmInfo | None = None
    if a is not None and new is AlarmState.RESOLVED and state is AlarmState.PENDING:
        changed = a.model_copy(update={"state": "resolved", "since_s": t, "value": _value(r)})
    elif a is not None and new is AlarmState.FIRING and state is AlarmState.PENDING:
        changed = a.model_copy(
            update={
                "state": "firing",
                "since_s": t,
                "fired_s": t,
                "value": _value(r),
                "severity": r.severity,
                "message": r.message,
            }
        )
    elif (
        a is not None and state is AlarmState.FIRING and level is Level.ABOVE
    ) and r.severity != a.severity:
        changed = a.model_copy(
            update={"severity": r.severity, "value": _value(r), "message": r.message}
        )
    return Slot(changed or a, below_since, slot.cycles), changed
