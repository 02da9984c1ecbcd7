"""The window-limited GLR on overlapping-window estimates: variance, scan, calibrated rate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from observer.changepoint import (
    GLR_TABLE,
    WINDOWS_S,
    _scan_series,
    glr_buffer_length,
    glr_scan,
    glr_table_threshold,
    glr_threshold,
    overlap_variance,
    pipeline_step,
)
from observer.errors import DimensionError


@pytest.mark.parametrize("r", [1.0, 4.0, 7.3, 10.0])
def test_overlap_variance_is_the_triangular_correlation_sum(r: float) -> None:
    """Oracle: 1' R 1 / n^2 with R the explicit Toeplitz correlation matrix."""
    for n in (1, 2, 5, 9, 10, 11, 40):
        lag = np.abs(np.subtract.outer(np.arange(n), np.arange(n)))
        R = np.maximum(0.0, 1.0 - lag / r) if r > 1 else np.eye(n)
        assert float(overlap_variance(n, r)) == pytest.approx(R.sum() / n**2, rel=1e-12)


def test_overlap_variance_matches_a_moving_sum_of_white_noise() -> None:
    """The correlation the calibration simulates is the one the variance assumes."""
    rng = np.random.default_rng(3)
    r, n = 10, 35
    w = rng.standard_normal((4000, n + r - 1))
    x = np.array([np.convolve(row, np.ones(r) / math.sqrt(r), mode="valid") for row in w])
    assert float(np.var(x.mean(axis=1))) == pytest.approx(float(overlap_variance(n, r)), rel=0.08)


def test_scan_finds_a_step_and_its_onset() -> None:
    """Two sigmas per estimate over the last 12 of 48 windows: 2 / sqrt(v(120) + v(360)) = 6.1."""
    stats, quiet = [], []
    for seed in range(5, 10):
        rng = np.random.default_rng(seed)
        w = rng.standard_normal(480 + 9)
        x = np.convolve(w, np.ones(10) / math.sqrt(10), mode="valid")
        quiet.append(glr_scan(x[:-120], 10.0, floor=1.0)[0])
        x[-120:] += 2.0
        stat, after = glr_scan(x, 10.0, floor=1.0)
        stats.append(stat)
        assert abs(after - 120) <= 25
    assert float(np.mean(stats)) == pytest.approx(6.1, abs=1.0)
    assert max(quiet) < glr_table_threshold(1 / 30, 900.0, 90.0) < min(stats)


def test_scan_rejects_bad_input() -> None:
    with pytest.raises(DimensionError, match="finite"):
        glr_scan([0.0, math.nan, 1.0], 2.0, floor=1.0)
    with pytest.raises(DimensionError, match="floor"):
        glr_scan(np.zeros(100), 2.0, floor=0.0)
    assert glr_scan(np.zeros(5), 10.0, floor=1.0) == (0.0, 0)


def test_the_table_is_the_simulation_at_the_ip_window() -> None:
    """The tabulated 900 s threshold is the Monte Carlo one (rounded up)."""
    h = glr_threshold(1 / 30, 10.0, 90.0)
    assert GLR_TABLE[900.0] == pytest.approx(h, abs=0.011)
    assert GLR_TABLE[900.0] >= h - 1e-9
    vals = [GLR_TABLE[w] for w in WINDOWS_S]
    assert vals == sorted(vals, reverse=True)


def test_false_alarm_rate_on_fresh_noise_is_at_most_the_calibrated_one() -> None:
    """60 fresh days of estimates at the bound (seed unlike the calibration's): <= ~2 alarms.

    The threshold allows 1 per 30 days; alarm episodes are counted as upcrossings that
    re-arm below half the threshold (the detector's clear). At the calibrated rate the
    count is Poisson(2): more than 6 would happen once in 220 runs.
    """
    W = 900.0
    dt = pipeline_step(W)
    r = W / dt
    h = glr_table_threshold(1 / 30, W, dt)
    rng = np.random.default_rng(99)
    for noise in (1.0, 1.7):  # at the physics limit, and above it (the learnt spread)
        n = int(60 * 86400 / dt) + glr_buffer_length(r)
        w = rng.standard_normal(n + 9)
        x = np.convolve(w, np.ones(10) / math.sqrt(10), mode="valid") * noise
        stat = _scan_series(x, r, glr_buffer_length(r), 1.0)
        alarms, armed = 0, True
        for s in stat:
            if armed and s >= h:
                alarms, armed = alarms + 1, False
            elif s < 0.5 * h:
                armed = True
        assert alarms <= 6, (noise, alarms)
