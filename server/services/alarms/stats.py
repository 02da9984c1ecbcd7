"""Alarm-system performance after EEMUA 191 and ISA-18.2: rates, chattering, stale, bad actors.

An *alarm* here is an annunciation: an alarm row that fired (``fired_s`` set). Pending
episodes that resolved without firing are not alarms; they are counted on their row
(``episodes``) and reported beside. Rates are per 10 minutes and per hour of session time
the session has seen data for (a looping replay adds every pass), so a demo replayed at
120x is judged by the plant time it showed, not by the minutes it took. EEMUA 191's
benchmarks: at most 1 alarm per 10 min is "manageable", about 1 per hour "very likely to
be acceptable".
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from ...messages import AlarmInfo

__all__ = ["STALE_AFTER_S", "AlarmStats", "BadActor", "alarm_stats"]

#: an alarm firing for longer than this (session time) is stale (EEMUA 191: 24 h)
STALE_AFTER_S = 86400.0
_BIN_S = 600.0


@dataclass(frozen=True)
class BadActor:
    """One alarm key with how often it fired and how many pending episodes it had."""

    model: str
    mode: int | None
    kind: str
    count: int
    episodes: int


@dataclass(frozen=True)
class AlarmStats:
    """What ``GET /api/sessions/{id}/alarm-stats`` returns (see :func:`alarm_stats`)."""

    observed_s: float
    alarms: int
    per_hour: float
    per_10min_mean: float
    per_10min_peak: int
    episodes: int
    chattering: list[AlarmInfo]
    stale: list[AlarmInfo]
    bad_actors: list[BadActor]

    def as_dict(self) -> dict[str, object]:
        """Return the statistics as plain JSON-able values."""
        return {
            "observed_s": self.observed_s,
            "alarms": self.alarms,
            "per_hour": self.per_hour,
            "per_10min_mean": self.per_10min_mean,
            "per_10min_peak": self.per_10min_peak,
            "episodes": self.episodes,
            "chattering": [a.model_dump() for a in self.chattering],
            "stale": [a.model_dump() for a in self.stale],
            "bad_actors": [vars(b) for b in self.bad_actors],
        }


def _row_span(rows: Iterable[AlarmInfo]) -> float:
    """Return the latest session time the rows of one pass mention (a lower bound of its span)."""
    times = [x for a in rows for x in (a.since_s, a.fired_s) if x is not None]
    return max(times, default=0.0)


def alarm_stats(
    alarms: Iterable[AlarmInfo],
    observed: Mapping[int, float],
    *,
    position_s: float,
    stale_after_s: float = STALE_AFTER_S,
    top: int = 5,
) -> AlarmStats:
    """Summarise a session's alarms.

    Parameters
    ----------
    alarms : iterable of AlarmInfo
        The session's alarm rows, every pass.
    observed : mapping of int to float
        Session time (s) seen per pass number; a pass absent here (history of an earlier
        server run) counts up to the latest time its rows mention.
    position_s : float
        The session's current time: an alarm firing since more than ``stale_after_s``
        before it is stale. NaN for a stopped session: then its last pass's latest time.
    stale_after_s : float
        Stale age, s (EEMUA 191: 24 h).
    top : int
        How many bad actors to list (most alarms first, then most pending episodes).

    Returns
    -------
    AlarmStats
        Alarms that fired (count, per hour, per 10 min mean and peak over 10 min bins of
        session time), the pending episodes, the chattering and stale alarms, the bad actors.
    """
    rows = list(alarms)
    by_pass: dict[int, list[AlarmInfo]] = defaultdict(list)
    for a in rows:
        by_pass[a.pass_number].append(a)
    passes = set(by_pass) | set(observed)
    observed_s = sum(
        observed[p] if p in observed else _row_span(by_pass[p]) for p in sorted(passes)
    )
    fired = [a for a in rows if a.fired_s is not None]
    bins = Counter((a.pass_number, math.floor((a.fired_s or 0.0) / _BIN_S)) for a in fired)
    per_10min = len(fired) / (observed_s / _BIN_S) if observed_s > 0 else 0.0
    now = position_s
    if not math.isfinite(now):
        last = max(by_pass, default=None)
        now = _row_span(by_pass[last]) if last is not None else 0.0
    stale = [
        a
        for a in rows
        if a.state == "firing" and a.fired_s is not None and now - a.fired_s > stale_after_s
    ]
    counts: Counter[tuple[str, int | None, str]] = Counter()
    episodes: Counter[tuple[str, int | None, str]] = Counter()
    for a in rows:
        key = (a.model, a.mode, a.kind)
        counts[key] += a.fired_s is not None
        episodes[key] += a.episodes
    ranked = sorted(episodes, key=lambda k: (-counts[k], -episodes[k], str(k)))
    return AlarmStats(
        observed_s=observed_s,
        alarms=len(fired),
        per_hour=6.0 * per_10min,
        per_10min_mean=per_10min,
        per_10min_peak=max(bins.values(), default=0),
        episodes=sum(episodes.values()),
        chattering=[a for a in rows if a.chattering],
        stale=stale,
        bad_actors=[BadActor(*k, counts[k], episodes[k]) for k in ranked[:top]],
    )
