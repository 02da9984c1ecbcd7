"""The model-wide detectors: observer health (NIS) and no data.

Like the mode detectors of :mod:`.detectors` they turn inputs into a
:class:`~.lifecycle.Reading` for the lifecycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from observer import Calibration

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

    - the level is the median of the blocks' NIS of the last ``smooth_s`` (120 s); a
      non-finite NIS (a filter that diverged) scores infinity at once;
    - the reference is the lowest level seen during the reference period, first taken
      ``min(reference_period_s, calibrate_s)`` (300 s) into the session: the observer
      starts from a zero state and its NIS takes the slowest pole's few time constants to
      settle (the demo's first 30 s blocks are 6600, 160, 16, ... times the settled level,
      which inflated a median reference about 12-fold); the lowest level only falls as
      the transient dies away, so a NIS rising within the reference period does not raise
      its own reference;
    - it pends above ``health_set`` (4) times the reference, fires after ``on_delay_s``
      (120 s) above, and resolves after ``off_delay_s`` (300 s) below ``health_clear`` (2);
      INVALID from ``health_invalid`` (50) times.
    """

    th: Thresholds
    calibrate_s: float = 300.0
    smooth_s: float = 120.0
    on_delay_s: float = 120.0
    off_delay_s: float = 300.0
    lowest: float = math.inf
    n: int = 0
    recent: list[tuple[float, float]] = field(default_factory=list)
    calibration: Calibration | None = None

    def _smooth(self, t_s: float, nis: float) -> float:
        """Return the median NIS of the last ``smooth_s`` (a new session time restarts it)."""
        if self.recent and t_s < self.recent[-1][0]:
            self.recent.clear()
        self.recent.append((t_s, nis))
        self.recent = [(t, v) for t, v in self.recent if t > t_s - self.smooth_s]
        vals = sorted(v for _, v in self.recent)
        k = len(vals)
        return vals[k // 2] if k % 2 else 0.5 * (vals[k // 2 - 1] + vals[k // 2])

    def observe(
        self, t_s: float, start_s: float, model: str, nis_per_output: float
    ) -> Reading | None:
        """Feed one block's mean NIS per output; None while calibrating on finite values."""
        th = self.th
        finite = math.isfinite(nis_per_output)
        level = self._smooth(t_s, nis_per_output) if finite else math.inf
        age = t_s - start_s
        first = min(th.reference_period_s, self.calibrate_s)
        if finite and age <= max(th.reference_period_s, first) and level > 0:
            self.lowest = min(self.lowest, level)
            self.n += 1
        if math.isfinite(self.lowest) and age >= first:
            self.calibration = Calibration(self.lowest, 0.0, self.n)
        if self.calibration is None and finite:
            return None
        base = self.calibration.baseline if self.calibration else 1.0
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
