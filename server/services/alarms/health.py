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
    """Mean NIS per output against its own reference level (INVALID when far off)."""

    th: Thresholds
    values: list[float] = field(default_factory=list)
    calibration: Calibration | None = None

    def observe(
        self, t_s: float, start_s: float, model: str, nis_per_output: float
    ) -> Reading | None:
        """Feed one block's mean NIS per output; None while calibrating on finite values."""
        th = self.th
        if self.calibration is None:
            if math.isfinite(nis_per_output):
                self.values.append(nis_per_output)
            if t_s - start_s >= min(th.reference_period_s, 300.0) and self.values:
                self.calibration = calibrate(self.values)
            if math.isfinite(nis_per_output):
                return None
        base = self.calibration.baseline if self.calibration else 1.0
        base = base if base > 0 else 1.0
        ratio = nis_per_output / base if math.isfinite(nis_per_output) else math.inf
        return Reading(
            score=ratio,
            set_at=th.health_set,
            clear_at=th.health_clear,
            severity="INVALID" if ratio >= th.health_invalid else "MINOR",
            value=nis_per_output,
            reference=base,
            message=f"observer of model {model}: NIS {ratio:.2g} times its reference level",
            hold_s=th.hold_s,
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
