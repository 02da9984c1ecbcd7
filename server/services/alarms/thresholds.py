"""The alarm engine's settings: thresholds, hold times, reference period."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from observer import MAX_RESONANCE_DAMPING

__all__ = ["Thresholds"]


@dataclass(frozen=True)
class Thresholds:
    """Set/clear thresholds (in calibrated sigmas), hold time and reference period."""

    set_sigma: float = 4.0
    clear_sigma: float = 2.5
    major_sigma: float = 8.0
    hold_s: float = 180.0
    reference_period_s: float = 1800.0
    min_reference_points: int = 5
    floor_factor: float = 1.5
    damping_set_sigma: float = 6.0
    damping_clear_sigma: float = 4.0
    health_set: float = 4.0
    health_clear: float = 2.0
    health_invalid: float = 50.0
    smooth_estimates: int = 5
    hold_estimates: int = 2
    max_excess: float = 1.5
    min_gate_points: int = 10
    #: the CUSUM's calibrated rate per mode (issue 11: at most 1 per mode per 30 days)
    false_alarms_per_day: float | None = 1.0 / 30.0
    max_damping_ratio_error: float = 3.0
    max_reference_damping: float = MAX_RESONANCE_DAMPING
    frequency_statistic: Literal["cusum", "glr", "median"] = "cusum"
    design_shift: float = 0.01
    cusum_h: float = 4.0
    cusum_min_h: float = 0.5
    cusum_clear: float = 0.5
    min_unit: float = 5e-4
