"""Frequency alarms by a window-limited GLR change detector (``frequency_statistic="glr"``).

The CUSUM of :class:`~.detectors.FrequencyCusum` measures each estimate against the
reference period's median, so that median's error (one 900 s window's worth of data for the
IP) adds to every comparison, and at 1 false alarm per mode per 30 days a -3 % drift of the
open-loop IP (0.9-1.4 % per window at the bound) cannot stand out within 45 min of onset
even at the physics bound. :class:`FrequencyGlr` instead keeps the last
:data:`observer.changepoint.HORIZON_WINDOWS` windows of estimates (12 h for the IP) and asks,
at every estimate, whether the mean after some onset differs from the mean before it
(:func:`observer.changepoint.glr_scan`): the baseline is all the data before the onset and
one estimate's noise is learnt from the buffer (never below the physics limit), so the
longer the mode has been watched the sooner a drift stands out. Its threshold gives
``false_alarms_per_day`` per mode from simulation (:func:`observer.changepoint.glr_threshold`,
tabulated for 1 per 30 days); ``bench/detection.py --statistic glr`` measures it on plants.

Single estimates are winsorised at 8 physics limits around the buffer's median (a
neighbouring mode's pole matched for a window is not a drift). The alarm pends when the
statistic passes the threshold, fires one estimate later if still above, and resolves below
``cusum_clear`` times it (the onset has left the buffer, or the mode came back).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from observer import glr_buffer_length, glr_scan, glr_table_threshold

from .detectors import FrequencyCusum, TrackedValue
from .lifecycle import Reading

__all__ = ["FrequencyGlr"]

#: Winsorising half-width around the buffer's median, in physics limits.
_CLIP = 8.0


@dataclass
class FrequencyGlr(FrequencyCusum):
    """Window-limited GLR of the tracked relative frequency (module docstring)."""

    times: list[float] = field(default_factory=list)
    buffer: list[float] = field(default_factory=list)
    sigmas: list[float] = field(default_factory=list)
    step_s: float = math.nan
    stat: float = 0.0

    def _keep(self, t_s: float, rel: float, sigma: float) -> None:
        if self.times and t_s < self.times[-1]:  # the session was sought back
            self.times.clear()
            self.buffer.clear()
            self.sigmas.clear()
        if math.isfinite(rel) and sigma > 0:
            self.times.append(t_s)
            self.buffer.append(rel)
            self.sigmas.append(sigma)

    def _overlap(self, window_s: float) -> float:
        """``W / dt``: the current window over the estimates' median interval."""
        if not math.isfinite(self.step_s) and len(self.times) >= 3:
            self.step_s = float(np.median(np.diff(self.times)))
        W = window_s if math.isfinite(window_s) and window_s > 0 else self.ref_window_s
        if not (math.isfinite(W) and math.isfinite(self.step_s) and self.step_s > 0):
            return 1.0
        return max(1.0, W / self.step_s)

    def observe(
        self, x: TrackedValue, *, start_s: float, gate: bool, firing: bool, label: str
    ) -> Reading | None:
        """Feed one estimate; a reading once calibrated and past the gate."""
        raw, raw_sigma, fit_rel = x.relative()
        unit_sigma = fit_rel if math.isfinite(fit_rel) and fit_rel > 0 else raw_sigma
        self._keep(x.t_s, raw, unit_sigma)
        if self.calibration is None:
            self._calibrate(x, start_s, unit_sigma)
            return None
        if not math.isfinite(raw) or not gate:
            return None
        r = self._overlap(x.window_s)
        k = glr_buffer_length(r)
        del self.times[:-k], self.buffer[:-k], self.sigmas[:-k]
        floor = max(float(np.median(self.sigmas)), self.th.min_unit)
        v = np.asarray(self.buffer)
        med = float(np.median(v))
        v = np.clip(v, med - _CLIP * floor, med + _CLIP * floor)
        stat, after = glr_scan(v, r, floor=floor)
        fa = self.th.false_alarms_per_day
        W, dt = r * self.step_s, self.step_s
        ok = fa is not None and fa > 0 and math.isfinite(W)
        h = glr_table_threshold(float(fa or 0.0), W, dt) if ok else self.th.cusum_h
        self.h, self.stat = h, stat
        shift = float(np.mean(v[-after:]) - np.mean(v[:-after])) if after else 0.0
        return Reading(
            score=stat / h,
            set_at=1.0,
            clear_at=self.th.cusum_clear,
            severity="MAJOR" if stat >= 2 * h else "MINOR",
            value=x.value,
            reference=x.reference,
            message=(
                f"frequency of mode {label} is {x.value:.6g} against {x.reference:.6g} "
                f"({100 * shift:+.3g} % since {after} estimates ago against the "
                f"{len(v) - after} before; GLR {stat:.1f} against {h:.2f})"
            ),
            hold_s=self._step_hold(),
        )

    def _step_hold(self) -> float:
        return self.step_s if math.isfinite(self.step_s) else 0.0

    def settled(self, alarm: object, changed: bool) -> None:
        """Nothing to restart: the buffer slides on (the CUSUM's sums are not used)."""
