"""Change-point detection on overlapping-window estimates: a window-limited GLR.

A tracked frequency comes every ``dt`` seconds from a window of ``W`` seconds, so successive
estimates overlap and are correlated (about ``1 - j dt / W`` at lag ``j``: the share of data
two windows hold in common). A change of the mode at an unknown time, of unknown size and
sign, is looked for with the generalised likelihood ratio of a shift in mean (Lai 1995,
"Sequential changepoint detection in quality control and dynamical systems", J. R. Stat.
Soc. B 57, 613-658, sec. 3.2; Basseville & Nikiforov 1993, *Detection of Abrupt Changes*,
sec. 2.4.3): over the last ``K`` estimates, for every candidate onset leaving ``L``
estimates after it, the mean after against the mean before,

    z_L = (mean_after - mean_before) / (sigma_L sqrt(v(L) + v(K - L))),

``v(n)`` the variance of a mean of ``n`` consecutive estimates relative to one estimate's
(:func:`overlap_variance`), ``sigma`` one estimate's standard deviation learnt from the
buffer itself, never below the physics-limit floor: ``1.4826 MAD / sqrt 2`` of the
differences of estimates one window apart (independent windows; a drift shifts their
median, not their spread, and a step touches only a window's worth of them). The statistic
is ``max_L |z_L|``. Both the baseline and the noise are learnt from the data before the
onset, so the longer the mode has been watched, the smaller the shift that stands out: a
fixed reference period's baseline error does not add to every comparison (as it does in a
CUSUM around a reference mean).

Its threshold for a stated false-alarm rate has no closed form for correlated estimates and
a learnt variance: :func:`glr_threshold` finds it by simulating the statistic on Gaussian
estimates with the same overlap (a moving sum of white noise), fitting a Gumbel law to the
maxima over 6 h blocks (Gumbel 1958, *Statistics of Extremes*; the maxima of many weakly
dependent near-Gaussian statistics) and reading the level exceeded once in ``1 / per_day``
days. ``tests/observer/test_changepoint.py`` counts the alarms of fresh simulations at it.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import ArrayLike

from .errors import DimensionError
from .types import FloatArray

__all__ = [
    "GLR_TABLE",
    "HORIZON_WINDOWS",
    "WINDOWS_S",
    "glr_buffer_length",
    "glr_scan",
    "glr_table_threshold",
    "glr_threshold",
    "onsets",
    "overlap_variance",
    "pipeline_step",
]

#: Blocks whose maxima the Gumbel fit uses, s.
_BLOCK_S = 6 * 3600.0


def overlap_variance(n: ArrayLike, r: float) -> FloatArray:
    """Variance of the mean of ``n`` consecutive estimates relative to one estimate's.

    Parameters
    ----------
    n : array_like of int
        Numbers of estimates averaged (>= 1).
    r : float
        The overlap in estimates: ``W / dt`` (window over step); the correlation at lag
        ``j`` is ``max(0, 1 - j / r)`` (1 or less: independent estimates).

    Returns
    -------
    ndarray
        ``(n + 2 sum_{j=1}^{m} (n - j)(1 - j / r)) / n^2`` with ``m = min(n - 1,
        ceil(r) - 1)``: exact for that correlation, ``1 / n`` for ``r <= 1``, about
        ``r / n`` for ``n >> r``.
    """
    nn = np.asarray(n, dtype=np.float64)
    if np.any(nn < 1):
        raise DimensionError("overlap_variance needs n >= 1")
    if r <= 1:
        return np.asarray(1.0 / nn, dtype=np.float64)
    m = np.minimum(nn - 1.0, math.ceil(r) - 1.0)
    s1 = m * (m + 1) / 2
    s2 = m * (m + 1) * (2 * m + 1) / 6
    total = nn + 2 * (nn * m - s1 - nn * s1 / r + s2 / r)
    return np.asarray(total / (nn * nn), dtype=np.float64)


def onsets(k: int, r: float) -> FloatArray:
    """Candidate numbers of estimates after the onset in a buffer of ``k`` (as floats).

    At least one window (``ceil(r)``, at least 2) after and two before the onset, every
    ``max(1, r / 6)`` estimates (the statistic is smooth over a sixth of a window).
    """
    ra = max(2, math.ceil(r))
    step = max(1, int(r // 6))
    return np.arange(ra, k - 2 * ra + 1, step, dtype=np.float64)


def glr_scan(x: ArrayLike, r: float, *, floor: float) -> tuple[float, int]:
    """Return the GLR statistic of the newest estimate in ``x``: ``max |z_L|``, its ``L``.

    Parameters
    ----------
    x : (K,) array_like
        The buffer of estimates, oldest first (finite).
    r : float
        Overlap of successive estimates in estimates (``W / dt``).
    floor : float
        Least standard deviation of one estimate (the physics limit), > 0.

    Returns
    -------
    stat : float
        ``max_L |z_L|`` (module docstring); 0 when the buffer is too short for an onset.
    after : int
        The number of estimates after the most likely onset (0 with no onset).
    """
    v = np.asarray(x, dtype=np.float64)
    if v.ndim != 1 or not np.all(np.isfinite(v)):
        raise DimensionError("glr_scan needs a 1-D buffer of finite estimates")
    if not floor > 0:
        raise DimensionError(f"floor must be positive, got {floor}")
    L = onsets(v.size, r)
    if L.size == 0:
        return 0.0, 0
    v = v - v.mean()
    C = np.concatenate([[0.0], np.cumsum(v)])
    k = v.size
    Li = L.astype(np.int64)
    m = k - Li
    sig = max(floor, _spread(v, r))
    z = (C[k] - C[m]) / L - C[m] / m
    z /= sig * np.sqrt(overlap_variance(L, r) + overlap_variance(m, r))
    j = int(np.argmax(np.abs(z)))
    return float(abs(z[j])), int(Li[j])


def _spread(v: FloatArray, r: float) -> float:
    """One estimate's standard deviation from differences one window apart (robust)."""
    lag = max(1, round(r))
    d = v[lag:] - v[:-lag]
    if d.size < 4:
        return 0.0
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / math.sqrt(2.0))


def _scan_series(x: FloatArray, r: float, k: int, floor: float) -> FloatArray:
    """Return the statistic at every time of a long series once its buffer holds ``k``.

    The spread is learnt every ``max(r, k / 12)`` estimates (:func:`glr_scan` learns it at
    every estimate; over a buffer of 48 windows it moves little in four) and held in between,
    to keep the simulation's cost down.
    """
    C = np.concatenate([[0.0], np.cumsum(x)])
    end = np.arange(k, x.size + 1)  # buffer x[end - k : end]
    hop = max(math.ceil(r), k // 12)
    sig = np.array([max(floor, _spread(x[e - k : e], r)) for e in end[::hop]])
    sig = np.repeat(sig, hop)[: end.size]
    best = np.zeros(end.size)
    for L in onsets(k, r):
        li = int(L)
        m = k - li
        z = (C[end] - C[end - li]) / L - (C[end - li] - C[end - k]) / m
        z /= sig * math.sqrt(float(overlap_variance(L, r)) + float(overlap_variance(m, r)))
        np.maximum(best, np.abs(z), out=best)
    return best


#: Buffer length in windows: the GLR looks back this many windows (12 h for the IP's 900 s;
#: 24 windows left a closed-loop IP drift undetectable at the bound, and learnt its noise
#: less well: threshold 4.79 against 4.45 at 1 per 30 days).
HORIZON_WINDOWS = 48

#: The windows (s) whose thresholds :data:`GLR_TABLE` holds, for estimates every
#: ``max(30 s, W / 10)`` (the pipeline's rule); a window is read at the largest entry not
#: above it (more independent windows a day: a higher threshold, so the rounding is
#: conservative).
WINDOWS_S = (120.0, 180.0, 240.0, 300.0, 450.0, 600.0, 900.0)

#: ``glr_threshold(1 / 30, W / step, step)`` for each of :data:`WINDOWS_S`, rounded up to
#: 0.01 (non-increasing in ``W``: fewer independent windows a day, a lower threshold);
#: ``bench/detection_glr.py`` computes them again.
GLR_TABLE: dict[float, float] = {
    120.0: 5.53,
    180.0: 5.15,
    240.0: 5.10,
    300.0: 5.02,
    450.0: 4.70,
    600.0: 4.68,
    900.0: 4.46,
}


def pipeline_step(window_s: float) -> float:
    """Return the pipeline's interval between estimates from a window: ``max(30, W / 10)``."""
    return max(30.0, window_s / 10.0)


def glr_table_threshold(per_day: float, window_s: float, step_s: float) -> float:
    """Return the GLR threshold for estimates every ``step_s`` from ``window_s`` windows.

    With the pipeline's step and 1 false alarm per 30 days it is :data:`GLR_TABLE`'s at
    the largest tabulated window not above ``window_s``; anything else is simulated
    (:func:`glr_threshold`: seconds, then cached).
    """
    grid = [w for w in WINDOWS_S if w <= window_s]
    if grid and abs(per_day - 1.0 / 30.0) < 1e-12 and abs(step_s - pipeline_step(window_s)) < 1:
        w = grid[-1]
        if w in GLR_TABLE:
            return GLR_TABLE[w]
        return glr_threshold(per_day, w / pipeline_step(w), pipeline_step(w))
    return glr_threshold(per_day, round(4 * window_s / step_s) / 4, float(round(step_s)))


@functools.lru_cache(maxsize=64)
def glr_threshold(per_day: float, r: float, step_s: float, *, days: float = 30.0) -> float:
    """Threshold of :func:`glr_scan` giving ``per_day`` false alarms (Monte Carlo, cached).

    Parameters
    ----------
    per_day : float
        Allowed false alarms per day (> 0), e.g. 1/30.
    r : float
        Overlap ``W / dt`` of successive estimates; the buffer holds
        :data:`HORIZON_WINDOWS` windows (:func:`glr_buffer_length`).
    step_s : float
        Interval between estimates, s.
    days : float
        Simulated time per noise level (seeded: the same threshold every call).

    Returns
    -------
    float
        The larger, over a tracker at the physics limit and one at twice it (the floor
        binds, or the learnt spread does), of the level the simulated statistic's 6 h
        maxima exceed once in ``1 / per_day`` days (Gumbel fit by moments).
    """
    if not (per_day > 0 and r > 0 and step_s > 0 and days > 0):
        raise DimensionError("glr_threshold needs positive per_day, r, step_s and days")
    k = glr_buffer_length(r)
    rw = max(1, round(r))
    n = int(days * 86400.0 / step_s) + k
    per_block = max(1, int(_BLOCK_S / step_s))
    blocks_per_alarm = (1.0 / per_day) * 86400.0 / _BLOCK_S
    rng = np.random.default_rng(20261217)
    out = 0.0
    for noise in (1.0, 2.0):
        w = rng.standard_normal(n + rw - 1)
        x = np.convolve(w, np.ones(rw) / math.sqrt(rw), mode="valid") * noise
        stat = _scan_series(x, r, k, 1.0)
        nb = stat.size // per_block
        mx = stat[: nb * per_block].reshape(nb, per_block).max(axis=1)
        beta = float(np.std(mx)) * math.sqrt(6.0) / math.pi
        mu = float(np.mean(mx)) - 0.5772156649 * beta
        out = max(out, mu - beta * math.log(-math.log1p(-1.0 / blocks_per_alarm)))
    return out


def glr_buffer_length(r: float) -> int:
    """Estimates the GLR keeps for an overlap ``r``: :data:`HORIZON_WINDOWS` windows, >= 48."""
    return max(48, round(HORIZON_WINDOWS * max(r, 1.0)))
