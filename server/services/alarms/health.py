"""The model-wide detectors: observer health (NIS) and no data.

Like the mode detectors of :mod:`.detectors` they turn inputs into a
:class:`~.lifecycle.Reading` for the lifecycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from observer import Calibration, calibrate

from .lifecycle import Reading
from .thresholds import Thresholds

__all__ = ["HealthDetector", "NoDataDetector"]


@dataclass
class HealthDetector:
    """Mean NIS per output, smoothed over session time, against its own reference level.

    Like the mode alarms it has a deadband, an on-delay and an off-delay, all in session
    time so that they do not depend on the block length (a 120x replay's blocks are a
    fraction of the fastest replay's 30 s, and a per-block ratio then crossed the set
    threshold and fell back below clear on single noisy blocks: 145 pending episodes in
    the demo's 2 h pass):

    - the score is the median of the blocks' NIS of the last ``smooth_s`` (120 s) over
      the reference level; a non-finite NIS (a filter that diverged) scores infinity at
      once;
    - the reference level is the median over ``calibrate_s`` (300 s) after the first
      ``settle_s`` (300 s): the observer starts from a zero state and its NIS takes the
      slowest observer pole's few time constants to settle (the demo's first blocks are
      6600, 160, 16, ... times the settled level, which inflated the old reference);
    - it pends above ``health_set`` (4) times the reference, fires after ``on_delay_s``
      (120 s) above, and resolves after ``off_delay_s`` (300 s) below ``health_clear`` (2);
      INVALID from ``health_invalid`` (50) times.
    """

    th: Thresholds
    settle_s: float = 300.0
    calibrate_s: float = 300.0
    smooth_s: float = 120.0
    on_delay_s: float = 120.0
    off_delay_s: float = 300.0
    values: list[float] = field(default_factory=list)
    recent: list[tuple[float, float]] = field(default_factory=list)
    calibration: Calibration | None = None

    def _smooth(self, t_s: float, nis: float) -> float:
        """Return the median NIS of the last ``smooth_s`` (a new session time restarts it)."""
        if self.recent and t_s < self.recent[-1][0]:
            self.recent.clear()
        self.recent.append((t_s, nis))
        self.recent = [(t, v) for t, v in self.recent if t > t_s - self.smooth_s]
        vals = sorted(v for _, v in self.recent)
        n = len(vals)
        return vals[n // 2] if n % 2 else 0.5 * (vals[n // 2 - 1] + vals[n // 2])

    def observe(
        self, t_s: float, start_s: float, model: str, nis_per_output: float
    ) -> Reading | None:
        """Feed one block's mean NIS per output; None while calibrating on finite values."""
        th = self.th
        finite = math.isfinite(nis_per_output)
        if self.calibration is None:
            age = t_s - start_s
            if finite and age >= self.settle_s:
                self.values.append(nis_per_output)
            if age >= self.settle_s + self.calibrate_s and self.values:
                self.calibration = calibrate(self.values)
            if finite:
                return None
        base = self.calibration.baseline if self.calibration else 1.0
        base = base if base > 0 else 1.0
        level = self._smooth(t_s, nis_per_output) if finite else math.inf
        ratio = level / base
        return Reading(
            score=ratio,
            set_at=th.health_set,
            clear_at=th.health_clear,
            severity="INVALID" if ratio >= th.health_invalid else "MINOR",
            value=nis_per_output,
            reference=base,
            message=(
                f"observer of model {model}: NIS {ratio:.2g} times its reference level "
                f"(median of {self.smooth_s:.0f} s)"
            ),
            hold_s=self.on_delay_s,
            off_hold_s=self.off_delay_s,
        )


@dataclass
class NoDataDetector:
    """A block without data scores infinity: an INVALID alarm that clears with data."""

    th: Thresholds

    def observe(self, present: bool) -> Reading:
        """Read whether a block had data."""
        return Reading(
            score=0.0 if present else math.inf,
            set_at=0.5,
            clear_at=0.5,
            severity="INVALID",
            value=1.0 if present else 0.0,
            reference=1.0,
            message="no data from the session's source",
            hold_s=self.th.hold_s,
        )
