"""What the operator asks of a session's alarms: suppression by design, filters and pages.

Pure functions over a list of :class:`~server.messages.AlarmInfo`, used alike for a running
session (its engine) and a stopped one (the table), so both answer the same.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Literal

from ...messages import AlarmInfo

__all__ = ["AlarmQuery", "query_alarms", "with_suppression"]

#: model-wide kinds: an active one suppresses the per-mode alarms it makes meaningless
_MODEL_WIDE = ("observer_health", "no_data")


def _suppressor(alarms: Iterable[AlarmInfo]) -> dict[str, str]:
    """Model (or ``*``: every model) -> the id of its firing model-wide alarm."""
    out: dict[str, str] = {}
    for a in alarms:
        if a.mode is None and a.kind in _MODEL_WIDE and a.state == "firing":
            out.setdefault(a.model, a.id)
    return out


def with_suppression(alarms: list[AlarmInfo]) -> list[AlarmInfo]:
    """Return the alarms with ``suppressed_by`` set from the model-wide alarms now firing.

    A per-mode alarm of a model whose observer health is in alarm (its estimates are not
    to be trusted), or of any model while the session has no data, is suppressed by design
    (ISA-18.2 section 6.3; EEMUA 191 calls these consequential alarms): the one model-wide
    alarm stands for them. Model-wide alarms are never suppressed.
    """
    by = _suppressor(alarms)
    out = []
    for a in alarms:
        sup = None if a.mode is None else by.get(a.model, by.get("*"))
        out.append(a if a.suppressed_by == sup else a.model_copy(update={"suppressed_by": sup}))
    return out


@dataclass(frozen=True)
class AlarmQuery:
    """Filters (each a set of accepted values; empty = any) and a page of the history.

    ``state`` takes lifecycle states (``firing``) and ISA states (``shelved``) alike; an
    alarm matches when either of its states is in it. ``order`` ``newest`` sorts by pass,
    then by the time the alarm was first raised, latest first.
    """

    model: frozenset[str] = field(default_factory=frozenset)
    mode: frozenset[int] = field(default_factory=frozenset)
    kind: frozenset[str] = field(default_factory=frozenset)
    severity: frozenset[str] = field(default_factory=frozenset)
    state: frozenset[str] = field(default_factory=frozenset)
    order: Literal["oldest", "newest"] = "oldest"
    offset: int = 0
    limit: int = 500

    def matches(self, a: AlarmInfo) -> bool:
        """Whether an alarm passes every filter."""
        return (
            (not self.model or a.model in self.model)
            and (not self.mode or a.mode in self.mode)
            and (not self.kind or a.kind in self.kind)
            and (not self.severity or a.severity in self.severity)
            and (not self.state or a.state in self.state or a.isa_state in self.state)
        )


def query_alarms(alarms: list[AlarmInfo], q: AlarmQuery) -> tuple[list[AlarmInfo], int]:
    """Return one page of the alarms that match ``q`` (oldest first given) and their count."""
    hits = [a for a in with_suppression(alarms) if q.matches(a)]
    if q.order == "newest":
        # stable: alarms raised at the same time keep their newest-created-first order
        hits = hits[::-1]
        hits.sort(key=lambda a: (a.pass_number, a.raised_s or 0.0), reverse=True)
    return hits[q.offset : q.offset + q.limit], len(hits)
