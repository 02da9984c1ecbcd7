"""observer.drift: CUSUM run lengths, rate-set thresholds, NIS bounds, whiteness."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal
import scipy.stats

from observer import (
    DimensionError,
    cusum_arl,
    cusum_threshold,
    cusum_update,
    nis_bounds,
    rate_threshold,
    whiteness,
    whiteness_bound,
)


def _run_lengths(k: float, h: float, runs: int, rng: np.random.Generator) -> np.ndarray:
    """Monte-Carlo run lengths of a one-sided CUSUM on N(0, 1) samples (an oracle)."""
    s = np.zeros(runs)
    stop = np.zeros(runs, dtype=int)
    for i in range(1, 20000):
        live = stop == 0
        if not live.any():
            break
        s[live] = np.maximum(0.0, s[live] + rng.standard_normal(int(live.sum())) - k)
        stop[live & (s > h)] = i
    return stop


def test_cusum_threshold_inverts_siegmunds_formula() -> None:
    for k, arl in [(0.5, 370.0), (1.0, 1e4), (3.0, 5e5)]:
        h = cusum_threshold(k, arl)
        assert cusum_arl(k, h) == pytest.approx(arl, rel=1e-9)
    # the textbook pair: k = 0.5, h = 5 gives a two-sided ARL0 of 465 (Montgomery 2009,
    # p. 410), i.e. one-sided 930 (1 / ARL = 1 / ARL+ + 1 / ARL-)
    assert cusum_threshold(0.5, 2 * 465.0) == pytest.approx(5.0, abs=0.05)
    # Siegmund's formula at k = 0.5, h = 4: 2 (e^5.166 - 5.166 - 1) = 336.6 (by hand)
    assert cusum_arl(0.5, 4.0) == pytest.approx(2 * (math.exp(5.166) - 6.166), rel=1e-12)
    # no threshold when even h = 0 runs longer, or when exp would overflow
    assert cusum_threshold(1.0, 1.0) == 0.0
    assert cusum_threshold(0.1, 1e300) == 0.0


@pytest.mark.parametrize(("k", "arl"), [(1.0, 200.0), (0.5, 300.0)])
def test_cusum_run_length_matches_monte_carlo(k: float, arl: float) -> None:
    """The independent oracle: mean run length of the simulated CUSUM at the solved h."""
    h = cusum_threshold(k, arl)
    stop = _run_lengths(k, h, 3000, np.random.default_rng(0))
    assert (stop > 0).all()
    # standard error of the mean of ~exponential run lengths: arl / sqrt(3000) ~ 1.8 %
    assert np.mean(stop) == pytest.approx(arl, rel=0.1)


def test_cusum_update_is_pages_two_sided_recursion() -> None:
    rng = np.random.default_rng(1)
    z = rng.standard_normal(500) + 0.3
    sp = sn = 0.0
    ref_p = ref_n = 0.0
    for x in z:
        sp, sn = cusum_update(sp, sn, float(x), 0.5, 0.25)
        ref_p = max(0.0, ref_p + 0.25 * (x - 0.5))
        ref_n = max(0.0, ref_n + 0.25 * (-x - 0.5))
        assert (sp, sn) == pytest.approx((ref_p, ref_n), abs=1e-12)
    assert sp > 0  # a positive shift grows the upper sum
    with pytest.raises(DimensionError, match="k must be positive"):
        cusum_arl(0.0, 1.0)


def test_rate_threshold_follows_the_stated_false_alarm_rate() -> None:
    """``per_day`` false alarms over ``86400 / T`` independent values: two-sided normal tail."""
    for per_day, T in [(0.1, 2520.0), (0.1, 442.0), (0.27, 864.0)]:
        z = rate_threshold(per_day, T)
        assert 2 * scipy.stats.norm.sf(z) * 86400.0 / T == pytest.approx(per_day, rel=1e-9)
    assert rate_threshold(0.27, 864.0) == pytest.approx(3.0, abs=1e-3)
    assert rate_threshold(100.0, 3600.0) == 2.5  # never below the floor
    assert rate_threshold(100.0, 3600.0, floor=0.0) == pytest.approx(
        scipy.stats.norm.isf(0.25), rel=1e-12
    )  # p capped at 0.5


def test_nis_bounds_are_the_chi_square_mean_band() -> None:
    # the mean of n chi2(p) is chi2(n p) / n: the normal band approaches its quantiles
    p, n = 3, 2000
    lo, hi = nis_bounds(p, n)
    exact = scipy.stats.chi2.ppf([0.025, 0.975], n * p) / n
    np.testing.assert_allclose([lo, hi], exact, rtol=2e-3)
    # and holds ~95 % of simulated means of a consistent filter's NIS
    rng = np.random.default_rng(2)
    means = rng.chisquare(p, size=(4000, n)).mean(axis=1)
    assert np.mean((means > lo) & (means < hi)) == pytest.approx(0.95, abs=0.015)
    assert nis_bounds(3, 1) == (0.0, pytest.approx(3 + 1.96 * math.sqrt(6)))


def test_whiteness_of_white_and_coloured_innovations() -> None:
    rng = np.random.default_rng(3)
    n = 3000
    # AR(1) with coefficient a: the lag-1 autocorrelation is a, the largest of all lags
    e = rng.standard_normal(n)
    ar = scipy.signal.lfilter([1.0], [1.0, -0.6], e)
    assert whiteness(np.vstack([e, ar])) == pytest.approx(0.6, abs=0.05)
    # white innovations stay inside the bound about 95 % of the time (20 lags, one output)
    inside = [whiteness(rng.standard_normal((1, n))) < whiteness_bound(n) for _ in range(400)]
    assert np.mean(inside) == pytest.approx(1 - 20 * 2 * scipy.stats.norm.sf(3.0), abs=0.04)
    # too short, or nothing varies: no statistic
    assert math.isnan(whiteness(rng.standard_normal((2, 79))))
    assert math.isnan(whiteness(np.ones((2, 500))))
    assert whiteness_bound(0) is None
    with pytest.raises(DimensionError, match="innovations must be"):
        whiteness(np.zeros(100))
