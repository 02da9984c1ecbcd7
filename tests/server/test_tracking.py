"""observer.tracking: known answers on simulated modes, the physics limit, matching, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from observer import (
    DimensionError,
    calibrate,
    damping_uncertainty,
    drift_score,
    frequency_uncertainty,
    track_modes,
)


def _modes(
    modes: list[tuple[float, float]], C: np.ndarray, duration_s: float, fs: float, seed: int
) -> np.ndarray:
    """Exact discretisation of noise-driven modes, outputs ``C @ positions`` + 1 % noise."""
    rng = np.random.default_rng(seed)
    n = len(modes)
    Ac = scipy.linalg.block_diag(
        *[np.array([[0, 1], [-((2 * np.pi * f) ** 2), -2 * z * 2 * np.pi * f]]) for f, z in modes]
    )
    Ad = scipy.linalg.expm(Ac / fs)
    N = int(duration_s * fs)
    w = rng.standard_normal((n, N))
    x = np.zeros(2 * n)
    pos = np.empty((n, N))
    for k in range(N):
        pos[:, k] = x[0::2]
        x = Ad @ x
        x[1::2] += w[:, k]
    y = C @ (pos / pos.std(axis=1, keepdims=True))
    return y + 0.01 * rng.standard_normal(y.shape)


def test_physics_limit_of_the_issue() -> None:
    # "about 0.7 % for the IP's 0.035 Hz, Q 23 mode from 30 minutes" (issue 4)
    rel = frequency_uncertainty(0.035, 1 / 46, 1800.0) / 0.035
    assert rel == pytest.approx(math.sqrt((1 / 46) / (2 * math.pi * 0.035 * 1800)))
    assert 0.006 < rel < 0.008
    # damping: sigma_zeta / zeta = 1 / sqrt(2 pi f T zeta)
    assert damping_uncertainty(0.5, 0.01, 600) == pytest.approx(
        0.01 / math.sqrt(2 * math.pi * 0.5 * 600 * 0.01)
    )


@pytest.mark.parametrize(("f_hz", "zeta"), [(0.33, 0.01), (1.2, 0.005)])
def test_single_mode_known_answer(f_hz: float, zeta: float) -> None:
    fs, T = 10.0, 600.0
    y = _modes([(f_hz, zeta)], np.array([[1.0]]), T, fs, seed=1)
    [est] = track_modes(y, fs, [f_hz * 1.01], [zeta])  # the reference is off by 1 %
    assert est.valid
    sigma = frequency_uncertainty(f_hz, zeta, T)
    assert est.frequency_sigma_hz == pytest.approx(sigma, rel=0.5)
    assert abs(est.frequency_hz - f_hz) < 4 * sigma
    assert 0.4 * zeta < est.damping_ratio < 2.5 * zeta
    assert est.duration_s == pytest.approx(T)


def test_close_modes_on_different_channels_are_matched_one_to_one() -> None:
    fs, T = 10.0, 900.0
    C = np.array([[1.0, 0.1], [0.1, 1.0]])
    y = _modes([(0.50, 0.01), (0.56, 0.01)], C, T, fs, seed=2)
    shapes = C.T.astype(complex)  # mode i shows on channel i
    a, b = track_modes(y, fs, [0.5, 0.56], [0.01, 0.01], shapes=shapes)
    assert a.frequency_hz == pytest.approx(0.50, rel=0.01)
    assert b.frequency_hz == pytest.approx(0.56, rel=0.01)
    [only_b] = track_modes(y, fs, [0.5, 0.56], [0.01, 0.01], shapes=shapes, only=[1])
    assert only_b.index == 1
    assert only_b.frequency_hz == pytest.approx(b.frequency_hz)


def test_a_frequency_shift_is_seen() -> None:
    fs, T = 10.0, 600.0
    f0 = 0.4
    for shift in (0.0, 0.02):
        y = _modes([(f0 * (1 + shift), 0.01)], np.array([[1.0]]), T, fs, seed=3)
        [e] = track_modes(y, fs, [f0], [0.01])
        assert e.frequency_hz / f0 - 1 == pytest.approx(shift, abs=4 * e.frequency_sigma_hz / f0)


def test_bad_input() -> None:
    with pytest.raises(DimensionError, match="y must be"):
        track_modes(np.zeros(10), 10.0, [1.0], [0.01])
    with pytest.raises(DimensionError, match="non-finite"):
        track_modes(np.full((1, 100), np.nan), 10.0, [1.0], [0.01])
    with pytest.raises(DimensionError, match="shapes has shape"):
        track_modes(np.zeros((2, 100)), 10.0, [1.0], [0.01], shapes=np.ones((1, 3)))
    with pytest.raises(DimensionError, match="reference_damping"):
        track_modes(np.zeros((1, 100)), 10.0, [1.0, 2.0], [0.01])
    [e] = track_modes(np.zeros((1, 20)), 10.0, [1.0], [0.01])  # too short: no estimate
    assert not e.valid


def test_calibration_and_drift_score() -> None:
    rng = np.random.default_rng(0)
    v = 0.01 + 0.002 * rng.standard_normal(5000)
    c = calibrate(np.append(v, np.nan))
    assert c.n == 5000
    assert c.baseline == pytest.approx(np.median(v))
    assert c.spread == pytest.approx(0.002, rel=0.05)
    assert calibrate([1.0, 1.0, 1.0], floor=0.5).spread == 0.5
    assert drift_score(c.baseline + 3 * c.spread, c) == pytest.approx(3.0)
    assert math.isnan(drift_score(1.0, calibrate([])))
