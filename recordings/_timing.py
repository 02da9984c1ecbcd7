"""Timing of the samples read: gaps, duplicate and out-of-order timestamps."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

__all__ = ["TimingIssue", "TimingReport", "timing_report"]


@dataclass(frozen=True)
class TimingIssue:
    """One irregularity of a channel's timestamps.

    Attributes
    ----------
    kind : {"gap", "duplicate", "out_of_order"}
        A gap (more than 1.5 sample periods between consecutive samples), a repeated
        timestamp, or a timestamp earlier than the one before it.
    topic : str
        The channel's topic.
    t_s : float
        Time of the sample after which it occurs, s since the recording's start.
    duration_s : float
        The gap length (``gap``), zero (``duplicate``) or how far back the time jumps
        (``out_of_order``), s.
    """

    kind: Literal["gap", "duplicate", "out_of_order"]
    topic: str
    t_s: float
    duration_s: float

    def __str__(self) -> str:
        if self.kind == "gap":
            return f"{self.topic}: gap of {self.duration_s:.6g} s after t = {self.t_s:.6g} s"
        if self.kind == "duplicate":
            return f"{self.topic}: duplicate timestamp at t = {self.t_s:.6g} s"
        return (
            f"{self.topic}: timestamp goes back {self.duration_s:.6g} s after t = {self.t_s:.6g} s"
        )


@dataclass(frozen=True)
class TimingReport:
    """Gaps, duplicates and out-of-order timestamps of the channels read."""

    issues: tuple[TimingIssue, ...] = ()
    n_samples: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when every channel is regularly sampled."""
        return not self.issues

    def count(self, kind: str) -> int:
        """Return the number of issues of one kind."""
        return sum(1 for i in self.issues if i.kind == kind)

    def __str__(self) -> str:
        if self.ok:
            return "timing: regular"
        head = (
            f"timing: {self.count('gap')} gap(s), {self.count('duplicate')} duplicate(s), "
            f"{self.count('out_of_order')} out-of-order timestamp(s)"
        )
        shown = [f"  {i}" for i in self.issues[:10]]
        more = len(self.issues) - len(shown)
        return "\n".join([head, *shown] + ([f"  ... and {more} more"] if more > 0 else []))


def timing_report(
    times: Mapping[str, NDArray[np.int64]], start_ns: int, sample_rate_hz: float
) -> TimingReport:
    """Return the timing issues of each topic's log times (file order), ns."""
    period_ns = 1e9 / sample_rate_hz if sample_rate_hz > 0 else math.inf
    issues: list[TimingIssue] = []
    for topic, t in sorted(times.items()):
        if t.size < 2:
            continue
        d = np.diff(t)
        rel = (t[:-1] - start_ns) * 1e-9
        for i in np.flatnonzero((d > 1.5 * period_ns) | (d <= 0)):
            if d[i] == 0:
                issues.append(TimingIssue("duplicate", topic, float(rel[i]), 0.0))
            elif d[i] < 0:
                issues.append(TimingIssue("out_of_order", topic, float(rel[i]), -d[i] * 1e-9))
            else:
                issues.append(TimingIssue("gap", topic, float(rel[i]), d[i] * 1e-9))
    return TimingReport(tuple(issues), {k: int(v.size) for k, v in times.items()})
