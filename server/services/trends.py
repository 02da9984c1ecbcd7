"""Server-side trends, like ndscope's second and minute trends.

Every named series is binned into 1 s and 1 min bins holding min, mean, max and count, so
a browser asks for at most a few thousand points however long the session has run.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

__all__ = ["Bin", "TrendStore"]

RESOLUTIONS = {"1s": 1.0, "1m": 60.0}


@dataclass
class Bin:
    """One closed or open bin."""

    t_s: float
    min: float
    max: float
    sum: float
    n: int

    @property
    def mean(self) -> float:
        """Mean of the bin's finite values."""
        return self.sum / self.n if self.n else math.nan


class _Series:
    def __init__(self, keep: dict[str, int]) -> None:
        self.open: dict[str, Bin | None] = dict.fromkeys(RESOLUTIONS)
        self.closed: dict[str, deque[Bin]] = {r: deque(maxlen=keep[r]) for r in RESOLUTIONS}
        self.fresh: dict[str, list[Bin]] = {r: [] for r in RESOLUTIONS}

    def add(self, t: float, v: float) -> None:
        for res, width in RESOLUTIONS.items():
            start = math.floor(t / width) * width
            b = self.open[res]
            if b is not None and b.t_s != start:
                if start < b.t_s:  # time went back (seek, loop): start over
                    self.closed[res].clear()
                else:
                    self.closed[res].append(b)
                    self.fresh[res].append(b)
                b = None
            if b is None:
                b = Bin(start, math.inf, -math.inf, 0.0, 0)
                self.open[res] = b
            if math.isfinite(v):
                b.min = min(b.min, v)
                b.max = max(b.max, v)
                b.sum += v
                b.n += 1


class TrendStore:
    """Trends of many named series."""

    def __init__(self, *, keep_s: float = 7200.0, keep_min: int = 7 * 24 * 60) -> None:
        self._keep = {"1s": int(keep_s), "1m": int(keep_min)}
        self.series: dict[str, _Series] = {}

    def add(self, name: str, t_s: float, value: float) -> None:
        """Add one sample of series ``name`` at session time ``t_s``."""
        s = self.series.get(name)
        if s is None:
            s = self.series[name] = _Series(self._keep)
        s.add(float(t_s), float(value))

    def history(
        self, resolution: str, *, names: list[str] | None = None, max_points: int | None = None
    ) -> dict[str, list[Bin]]:
        """Return the closed bins (and the open one) of every series at ``resolution``."""
        out: dict[str, list[Bin]] = {}
        for name, s in self.series.items():
            if names is not None and name not in names:
                continue
            bins = list(s.closed[resolution])
            b = s.open[resolution]
            if b is not None:
                bins.append(b)
            if max_points is not None and len(bins) > max_points:
                bins = bins[-max_points:]
            out[name] = bins
        return out

    def take_fresh(self, resolution: str) -> dict[str, list[Bin]]:
        """Bins closed since the previous call (for the ``trend`` frames)."""
        out: dict[str, list[Bin]] = {}
        for name, s in self.series.items():
            if s.fresh[resolution]:
                out[name] = s.fresh[resolution]
                s.fresh[resolution] = []
        return out
