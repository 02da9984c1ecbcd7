"""Drift and health statistics: CUSUM run lengths, rate-set thresholds, NIS, whiteness.

Pure numerics for watching a tracked quantity and a Kalman filter's innovations:

- :func:`cusum_arl`, :func:`cusum_threshold`: the in-control average run length of a
  one-sided CUSUM of unit-variance normal increments and its inverse (Siegmund 1985,
  *Sequential Analysis*, eq. 2.57, p. 27), and :func:`cusum_update`, one step of the
  two-sided CUSUM (Page 1954, *Biometrika* 41, pp. 100-115);
- :func:`rate_threshold`: the two-sided Gaussian threshold that a stated number of false
  alarms per day allows, for statistics that decorrelate over a known time;
- :func:`nis_bounds`: the band of the mean normalised innovation squared (Bar-Shalom, Li &
  Kirubarajan 2001, *Estimation with Applications to Tracking and Navigation*, sec. 5.4.2,
  pp. 234-236);
- :func:`whiteness`, :func:`whiteness_bound`: the largest normalised innovation
  autocorrelation and its bound (Mehra 1970, *IEEE TAC* 15, pp. 175-184; Bar-Shalom et
  al. 2001, p. 236).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.special
from numpy.typing import ArrayLike

from .errors import DimensionError

__all__ = [
    "cusum_arl",
    "cusum_threshold",
    "cusum_update",
    "nis_bounds",
    "rate_threshold",
    "whiteness",
    "whiteness_bound",
]

#: Siegmund's correction of the decision interval for the overshoot of normal increments
#: (``2 * 0.583``, Siegmund 1985, p. 27).
_OVERSHOOT = 1.166


def cusum_arl(k: float, h: float) -> float:
    """Average run length of a one-sided CUSUM in control (Siegmund's approximation).

    Parameters
    ----------
    k : float
        Reference value (allowance), in units of the increments' standard deviation; > 0.
    h : float
        Decision interval, same units.

    Returns
    -------
    float
        ``ARL0 = (exp(2 k b) - 2 k b - 1) / (2 k^2)`` with ``b = h + 1.166``, in samples,
        for ``S[n] = max(0, S[n-1] + z[n] - k)`` with ``z`` i.i.d. standard normal
        (Siegmund 1985, eq. 2.57, p. 27; Montgomery 2009, *Statistical Quality Control*,
        6th ed., p. 416). Within a few per cent of the exact run length for
        ``k >= 0.25, h >= 2``.

    Raises
    ------
    DimensionError
        When ``k`` is not positive.
    """
    if not k > 0:
        raise DimensionError(f"k must be positive, got {k}")
    b = 2.0 * k * (h + _OVERSHOOT)
    return (math.expm1(b) - b) / (2.0 * k * k)


def cusum_threshold(k: float, arl: float) -> float:
    """Decision interval ``h`` of a one-sided CUSUM with in-control run length ``arl``.

    Parameters
    ----------
    k : float
        Reference value in units of the increments' standard deviation; > 0.
    arl : float
        Wanted average run length in control, in independent samples.

    Returns
    -------
    float
        ``h`` solving :func:`cusum_arl` ``(k, h) = arl`` (bisection to machine precision);
        0 when even ``h = 0`` gives a longer run, or when ``h`` would pass the point where
        ``exp`` overflows (``2 k b > 700``).

    Raises
    ------
    DimensionError
        When ``k`` is not positive.
    """
    if not k > 0:
        raise DimensionError(f"k must be positive, got {k}")
    lo, hi = -_OVERSHOOT, min(200.0, 700.0 / (2 * k) - _OVERSHOOT)  # exp overflows past 709
    if cusum_arl(k, 0.0) >= arl or cusum_arl(k, hi) < arl:
        return 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if cusum_arl(k, mid) < arl:
            lo = mid
        else:
            hi = mid
    return hi


def cusum_update(
    s_pos: float, s_neg: float, z: float, k: float, weight: float = 1.0
) -> tuple[float, float]:
    """One step of the two-sided CUSUM (Page 1954).

    Parameters
    ----------
    s_pos, s_neg : float
        The upper and lower sums before the step (>= 0).
    z : float
        The standardised increment.
    k : float
        Reference value, same units as ``z``.
    weight : float
        Weight of this increment (1 for an independent sample; ``dt / W`` for an
        estimate from a window ``W`` that overlaps the previous one by ``W - dt``).

    Returns
    -------
    s_pos, s_neg : float
        ``max(0, s_pos + w (z - k))`` and ``max(0, s_neg + w (-z - k))``.
    """
    return max(0.0, s_pos + weight * (z - k)), max(0.0, s_neg + weight * (-z - k))


def rate_threshold(per_day: float, independent_s: float, *, floor: float = 2.5) -> float:
    """Two-sided Gaussian threshold giving ``per_day`` false alarms of one statistic.

    Parameters
    ----------
    per_day : float
        Allowed false alarms per day (> 0).
    independent_s : float
        Time over which the statistic decorrelates, s (clipped at 1 s): a day holds
        ``86400 / independent_s`` independent values.
    floor : float
        The threshold is never below this.

    Returns
    -------
    float
        ``z`` with ``P(|N(0, 1)| > z) = per_day / n`` (at most 0.5), in standard deviations.
    """
    n = 86400.0 / max(independent_s, 1.0)
    p = min(0.5, per_day / n)
    return max(floor, float(scipy.special.ndtri(1.0 - p / 2.0)))


def nis_bounds(n_outputs: int, n_samples: int, *, z: float = 1.96) -> tuple[float, float]:
    """Band of the mean NIS of a consistent filter over ``n_samples`` samples.

    Parameters
    ----------
    n_outputs : int
        Outputs ``p``: each NIS sample is chi-square with ``p`` degrees of freedom.
    n_samples : int
        Samples averaged (at least 1).
    z : float
        Normal quantile of the band (1.96: 95 %).

    Returns
    -------
    lo, hi : float
        ``p -/+ z sqrt(2 p / n)``, the normal approximation of the mean of ``n``
        independent chi-square(``p``) values (Bar-Shalom et al. 2001, sec. 5.4.2,
        p. 235); the lower end is clipped at 0.
    """
    half = z * math.sqrt(2.0 * n_outputs / max(1, n_samples))
    return max(0.0, n_outputs - half), n_outputs + half


def whiteness(innovations: ArrayLike, lags: int = 20) -> float:
    """Largest normalised autocorrelation of innovations over lags ``1..lags``.

    Parameters
    ----------
    innovations : (n_outputs, n_samples) array_like
        Innovation sequences, one row per output.
    lags : int
        Largest lag.

    Returns
    -------
    float
        ``max_{p, 1 <= j <= lags} |sum_k e_p[k] e_p[k + j]| / sum_k e_p[k]^2`` of the
        mean-removed rows (rows without variance left out); NaN with fewer than
        ``4 lags`` samples or no varying row. For white innovations each lag's value is
        about ``N(0, 1 / n)`` (Mehra 1970, p. 177), see :func:`whiteness_bound`.

    Raises
    ------
    DimensionError
        When ``innovations`` is not 2-D.
    """
    E = np.asarray(innovations, dtype=np.float64)
    if E.ndim != 2:
        raise DimensionError(f"innovations must be (n_outputs, n_samples), got shape {E.shape}")
    n = E.shape[1]
    if n < 4 * lags:
        return math.nan
    X = E - E.mean(axis=1, keepdims=True)
    var = np.sum(X * X, axis=1)
    ok = var > 0
    if not ok.any():
        return math.nan
    X = X[ok]
    var = var[ok]
    r = [np.max(np.abs(np.sum(X[:, k:] * X[:, :-k], axis=1) / var)) for k in range(1, lags + 1)]
    return float(max(r))


def whiteness_bound(n_samples: int) -> float | None:
    """Bound of :func:`whiteness` for white innovations: ``3 / sqrt(n)``, None for ``n = 0``.

    Each lag's normalised autocorrelation of ``n`` white samples is about ``N(0, 1 / n)``
    (Mehra 1970, p. 177; Bar-Shalom et al. 2001, p. 236, use ``1.96 / sqrt(n)`` per lag
    for 95 %); three standard deviations keep the maximum over 20 lags and a few outputs
    inside the bound about 95 % of the time.
    """
    return 3.0 / math.sqrt(n_samples) if n_samples > 0 else None
