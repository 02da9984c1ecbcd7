"""The four detectors: frequency CUSUM, running-median drift, observer health, no data.

Each turns its inputs into a :class:`~.lifecycle.Reading` (a score against thresholds)
or None while it calibrates or has nothing to say; the engine feeds readings to the
lifecycle. Their statistics (CUSUM, run lengths, rate-set thresholds) are
:mod:`observer.drift`'s. Frequency alarms use :class:`FrequencyCusum` by default
(``frequency_statistic="cusum"``): a step or drift is found about as soon as the windows
holding it have accumulated the evidence, not after a median of five windows has turned.
Damping alarms (and frequency alarms with ``"median"``) use :class:`MedianDrift`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from observer import Calibration, calibrate, cusum_threshold, cusum_update, drift_score
from observer import rate_threshold as _rate_threshold

from ...messages import AlarmInfo
from .lifecycle import Reading
from .thresholds import Thresholds

__all__ = [
    "FrequencyCusum",
    "MedianDrift",
    "ModeDetector",
    "TrackedValue",
]

Limits = dict[str, list[float]]


@dataclass(frozen=True)
class TrackedValue:
    """One tracked estimate of a mode's frequency or damping, with its uncertainties.

    ``sigma`` is the physics-limit uncertainty, ``fit_sigma`` the fit's own (NaN when the
    tracker has none), ``window_s`` the window the estimate comes from.
    """

    t_s: float
    value: float
    reference: float
    sigma: float
    window_s: float = math.nan
    fit_sigma: float = math.nan

    def relative(self) -> tuple[float, float, float]:
        """Return the drift ``value / reference - 1`` and both sigmas relative to it."""
        if not self.reference:
            return math.nan, math.nan, math.nan
        ref = abs(self.reference)
        return self.value / self.reference - 1.0, self.sigma / ref, self.fit_sigma / ref


def excess(raw: list[tuple[float, float]]) -> float:
    """Robust spread of ``(value - median) / sigma``: scatter in units of the physics limit."""
    if len(raw) < 3:
        return math.inf
    vals = sorted(v for v, _ in raw)
    med = vals[len(vals) // 2]
    r = sorted(abs(v - med) / s for v, s in raw)
    return 1.4826 * r[len(r) // 2]


def _median_high(values: list[float]) -> float:
    """Return the upper median (the reference period's statistics use it throughout)."""
    return sorted(values)[len(values) // 2]


@dataclass
class ModeDetector:
    """What both mode detectors keep: the reference period's record and the gate's inputs."""

    th: Thresholds
    reference: float = math.nan
    n_seen: int = 0
    n_valid: int = 0
    ref_seen: int = 0
    calibration: Calibration | None = None
    excess: float = math.nan
    ref_window_s: float = math.nan
    values: list[float] = field(default_factory=list)
    raw: list[tuple[float, float]] = field(default_factory=list)

    def count(self, value: float, reference: float) -> None:
        """Note one estimate (valid or not) of the mode whose model value is ``reference``."""
        self.reference = reference
        self.n_seen += 1
        self.n_valid += int(math.isfinite(value))

    def limits(self, reference: float) -> Limits | None:
        """Return the MINOR and MAJOR set limits (in the quantity's unit), once calibrated."""
        c = self.calibration
        if c is None:
            return None
        return {
            sev: [
                reference * (1 + c.baseline - k * c.spread),
                reference * (1 + c.baseline + k * c.spread),
            ]
            for sev, k in (("MINOR", self.th.set_sigma), ("MAJOR", self.th.major_sigma))
        }

    def settled(self, alarm: AlarmInfo | None, changed: bool) -> None:
        """Hear what the lifecycle made of the reading (nothing to do by default)."""


@dataclass
class MedianDrift(ModeDetector):
    """Running median of relative drifts against the reference period.

    A median, not a mean: the tracker sometimes matches a neighbouring mode's pole for one
    or two windows (the two IP translation modes are 11 % apart), and those isolated
    windows must not reset a pending alarm. During the first ``reference_period_s`` of a
    session the estimates are collected; their median is the baseline and their robust
    spread, never below ``floor_factor`` (1.5) times the median's physics limit, is the
    unit (:func:`observer.calibrate`). Frequency medians set at the threshold that gives
    ``false_alarms_per_day`` per mode (:func:`observer.rate_threshold`) and clear 1.5
    sigmas lower; damping medians at 6 and 4. A median of ``k`` windows of length ``W``
    taken every ``dt`` rests on ``W + (k - 1) dt`` seconds of data, so its limit is the
    single window's times ``sqrt(W / (W + (k - 1) dt))`` (the windows overlap: averaging
    them gains only the new data they bring).
    """

    kind: Literal["frequency", "damping"] = "damping"
    floors: list[float] = field(default_factory=list)
    windows: list[float] = field(default_factory=list)
    recent: list[tuple[float, float]] = field(default_factory=list)
    span_s: float = 0.0

    def _smooth(
        self, t_s: float, rel: float, rel_sigma: float, window_s: float
    ) -> tuple[float, float, float]:
        """Return the running median, its physics-limit sigma and the estimate interval."""
        k = max(1, int(self.th.smooth_estimates))
        if self.recent and t_s < self.recent[-1][0]:
            self.recent.clear()  # the session was sought back: start the median again
        last_t = self.recent[-1][0] if self.recent else math.nan
        self.recent.append((t_s, rel))
        del self.recent[:-k]
        step = t_s - last_t if math.isfinite(last_t) else 0.0
        vals = sorted(v for _, v in self.recent if math.isfinite(v))
        if k == 1:
            return rel, rel_sigma, step
        if len(vals) < (k + 1) // 2 or not math.isfinite(rel):
            return math.nan, rel_sigma, step
        n = len(vals)
        med = float(vals[n // 2]) if n % 2 else float(0.5 * (vals[n // 2 - 1] + vals[n // 2]))
        self.span_s = self.recent[-1][0] - self.recent[0][0]
        if math.isfinite(window_s) and window_s > 0:
            rel_sigma = rel_sigma * math.sqrt(window_s / (window_s + self.span_s))
        return med, rel_sigma, step

    def _calibrate(self, x: TrackedValue, start_s: float, rel_sigma: float) -> None:
        t_s, window_s = x.t_s, x.window_s
        raw, raw_sigma, _ = x.relative()
        if math.isfinite(raw) and raw_sigma > 0:
            self.raw.append((raw, raw_sigma))
        # the reference spread is that of single windows (a conservative unit for the
        # median, which scatters less); the floor is the median's physics limit
        if math.isfinite(raw):
            self.values.append(raw)
            self.floors.append(rel_sigma if math.isfinite(rel_sigma) else raw_sigma)
            self.windows.append(window_s)
        if (
            t_s - start_s >= self.th.reference_period_s
            and len(self.values) >= self.th.min_reference_points
        ):
            finite = [f for f in self.floors if math.isfinite(f)]
            # successive windows overlap, so their spread understates the estimator's
            # noise; the physics limit (times floor_factor) bounds it from below
            floor = self.th.floor_factor * (_median_high(finite) if finite else 0.0)
            self.calibration = calibrate(self.values, floor=floor)
            self.excess = excess(self.raw)
            self.ref_seen = self.n_seen
            wins = [w for w in self.windows if math.isfinite(w)]
            self.ref_window_s = _median_high(wins) if wins else math.nan

    def observe(self, x: TrackedValue, *, start_s: float, gate: bool, label: str) -> Reading | None:
        """Feed one estimate; a reading once calibrated and past the gate."""
        t_s, value, reference, window_s = x.t_s, x.value, x.reference, x.window_s
        raw, raw_sigma, _ = x.relative()
        rel, rel_sigma, step_s = self._smooth(t_s, raw, raw_sigma, window_s)
        if self.calibration is None:
            self._calibrate(x, start_s, rel_sigma)
            return None
        if not math.isfinite(rel) or not gate:
            return None
        cal = self.calibration
        if math.isfinite(self.ref_window_s) and math.isfinite(window_s) and window_s > 0:
            scale = math.sqrt(min(1.0, self.ref_window_s / window_s))
            spread = max(cal.spread * scale, self.th.floor_factor * rel_sigma)
            cal = Calibration(cal.baseline, spread, cal.n)
        z = abs(drift_score(rel, cal))
        th = self.th
        set_at, clear_at = th.set_sigma, th.clear_sigma
        fa = th.false_alarms_per_day
        if fa is not None and fa > 0 and self.kind == "frequency" and math.isfinite(window_s):
            set_at = _rate_threshold(fa, window_s + self.span_s)
            clear_at = set_at - (th.set_sigma - th.clear_sigma)
        if self.kind == "damping":  # damping estimates scatter far more than frequencies
            set_at, clear_at = th.damping_set_sigma, th.damping_clear_sigma
        return Reading(
            score=z,
            set_at=set_at,
            clear_at=clear_at,
            severity="MAJOR" if z >= max(th.major_sigma, 2 * set_at) else "MINOR",
            value=value,
            reference=reference,
            message=(
                f"{self.kind} of mode {label} is {value:.6g} against {reference:.6g} "
                f"({z:.1f} sigma from the reference period)"
            ),
            hold_s=th.hold_estimates * step_s if step_s > 0 else th.hold_s,
        )


@dataclass
class FrequencyCusum(ModeDetector):
    """Two-sided CUSUM of the tracked relative frequency drift (Page 1954).

    Each estimate ``r = f / f_model - 1`` is standardised by the mode's unit ``u``
    (the reference period's median sigma, the fit's or else the physics limit, times
    the reference's excess scatter in those sigmas, never below ``min_unit``) around
    the reference median ``b``: ``z = (r - b) / u``.
    Successive windows overlap: an estimate ``dt`` after the previous one from a
    window ``W`` brings ``dt / W`` of new data, so it enters with weight
    ``w = min(1, dt / W)``; ``W / dt`` overlapping estimates (correlation ``1 - j dt /
    W`` at lag ``j``) then add to the variance of one independent estimate and the sums
    behave as a CUSUM over independent windows (:func:`observer.cusum_update`). ``k`` is
    half the design shift (``design_shift``, 1 %) in units (Page's optimal reference,
    Montgomery 2009, p. 410); ``h`` gives ``false_alarms_per_day`` per mode with two sides
    over ``86400 / W`` windows a day (:func:`observer.cusum_threshold`). ``z`` is clipped
    so that one window (a neighbour's pole matched once) moves ``S`` by at most ``h / 2``.
    The alarm pends when ``max(S+, S-)`` exceeds ``h``, fires one estimate later if still
    above, and resolves below ``cusum_clear h`` (``S`` is capped at ``2 h`` while firing,
    so it clears within ``1.5 h / k`` windows of the drift going away).
    """

    fit: list[tuple[float, float, float]] = field(default_factory=list)
    fit_based: int = 0
    unit: float = math.nan
    k: float = math.nan
    h: float = math.nan
    s_pos: float = 0.0
    s_neg: float = 0.0
    last_t: float = math.nan

    def _calibrate(self, x: TrackedValue, start_s: float, unit_sigma: float) -> None:
        t_s, window_s = x.t_s, x.window_s
        raw, raw_sigma, fit_rel = x.relative()
        if math.isfinite(raw) and raw_sigma > 0:
            self.raw.append((raw, raw_sigma))
        if math.isfinite(raw) and unit_sigma > 0:
            self.fit.append((raw, unit_sigma, window_s))
            self.values.append(raw)
            self.fit_based += int(unit_sigma == fit_rel)
        th = self.th
        if t_s - start_s < th.reference_period_s or len(self.values) < th.min_reference_points:
            return
        self.excess = excess(self.raw)
        self.ref_seen = self.n_seen
        b = calibrate(self.values).baseline
        e = excess([(v, s) for v, s, _ in self.fit])
        sig = _median_high([s for _, s, _ in self.fit])
        wins = [w for _, _, w in self.fit if math.isfinite(w)]
        self.ref_window_s = _median_high(wins) if wins else math.nan
        # the baseline itself is known only from the reference period's independent
        # windows: its error adds to every later comparison
        span = t_s - start_s
        n_eff = max(1.0, span / self.ref_window_s) if math.isfinite(self.ref_window_s) else 1
        # an outputs-only tracker is never taken to beat the physics limit by more than
        # the gate lets through (its scatter has heavier tails than a short reference
        # shows: bench/detection.py --excitation-rms 0)
        lo = 1.0
        if 2 * self.fit_based < len(self.fit) and math.isfinite(th.max_excess):
            lo = max(1.0, th.max_excess)
        self.unit = max(lo, e if math.isfinite(e) else lo) * math.sqrt(1 + 1 / n_eff)
        self.calibration = Calibration(b, max(self.unit * sig, th.min_unit), len(self.values))
        self.last_t = t_s

    def observe(
        self, x: TrackedValue, *, start_s: float, gate: bool, firing: bool, label: str
    ) -> Reading | None:
        """Feed one estimate; a reading once calibrated and past the gate."""
        t_s, value, reference, window_s = x.t_s, x.value, x.reference, x.window_s
        raw, raw_sigma, fit_rel = x.relative()
        unit_sigma = fit_rel if math.isfinite(fit_rel) and fit_rel > 0 else raw_sigma
        if self.calibration is None:
            self._calibrate(x, start_s, unit_sigma)
            return None
        if not math.isfinite(raw) or not gate:
            return None
        if math.isfinite(self.last_t) and t_s < self.last_t:
            self.s_pos = self.s_neg = 0.0  # the session was sought back
        dt = t_s - self.last_t if math.isfinite(self.last_t) and t_s > self.last_t else math.nan
        self.last_t = t_s
        W = window_s if math.isfinite(window_s) and window_s > 0 else self.ref_window_s
        w = min(1.0, dt / W) if math.isfinite(dt) and math.isfinite(W) and W > 0 else 1.0
        cal = self.calibration
        th = self.th
        # one unit for the whole session (a per-window sigma would move k and h with every
        # window); the reference's windows may be shorter than today's (the IP's grow
        # during the reference period): the unit shrinks with sqrt(T_ref / T), never grows
        scale = 1.0
        if math.isfinite(self.ref_window_s) and math.isfinite(W) and W > 0:
            scale = math.sqrt(min(1.0, self.ref_window_s / W))
        unit = max(cal.spread * scale, th.min_unit)
        z = (raw - cal.baseline) / unit
        k = max(0.5, 0.5 * th.design_shift / unit)
        fa = th.false_alarms_per_day
        if fa is not None and fa > 0:
            per_day = 86400.0 / (W if math.isfinite(W) and W > 0 else max(dt, 1.0))
            h = max(th.cusum_min_h, cusum_threshold(k, 2.0 * per_day / fa))
        else:
            h = th.cusum_h
        self.k, self.h = k, h
        c = k + 0.5 * h / w
        self.s_pos, self.s_neg = cusum_update(self.s_pos, self.s_neg, max(-c, min(c, z)), k, w)
        if firing:
            self.s_pos, self.s_neg = min(self.s_pos, 2 * h), min(self.s_neg, 2 * h)
        score = max(self.s_pos, self.s_neg) / h
        major = abs(z) >= max(th.major_sigma, 4 * k)
        return Reading(
            score=score,
            set_at=1.0,
            clear_at=th.cusum_clear,
            severity="MAJOR" if major else "MINOR",
            value=value,
            reference=reference,
            message=(
                f"frequency of mode {label} is {value:.6g} against {reference:.6g} "
                f"({100 * (raw - cal.baseline):+.3g} % from the reference period, "
                f"{z:+.1f} of its {100 * unit:.2g} % units; CUSUM {score:.1f} h)"
            ),
            hold_s=dt if math.isfinite(dt) else 0.0,
        )

    def settled(self, alarm: AlarmInfo | None, changed: bool) -> None:
        """Start the sums again when the alarm has just resolved."""
        if changed and alarm is not None and alarm.state == "resolved":
            self.s_pos = self.s_neg = 0.0

    def limits(self, reference: float) -> Limits | None:
        """Return the set limits: a drift beyond ``(k + h)`` units fires within about a window."""
        c = self.calibration
        if c is None or not (math.isfinite(self.k) and math.isfinite(self.h)):
            return super().limits(reference)
        u = c.spread
        minor = self.k + self.h
        major = max(self.th.major_sigma, 4 * self.k)
        return {
            "MINOR": [
                reference * (1 + c.baseline - minor * u),
                reference * (1 + c.baseline + minor * u),
            ],
            "MAJOR": [
                reference * (1 + c.baseline - major * u),
                reference * (1 + c.baseline + major * u),
            ],
        }
