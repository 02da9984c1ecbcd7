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
    with pytest.raises(DimensionError, match=r"y has shape \(10,\), expected \(n_channels"):
        track_modes(np.zeros(10), 10.0, [1.0], [0.01])
    with pytest.raises(DimensionError, match="y has a non-finite sample at channel 0, index 0"):
        track_modes(np.full((1, 100), np.nan), 10.0, [1.0], [0.01])
    with pytest.raises(DimensionError, match="fs_hz must be a positive sample rate, got 0"):
        track_modes(np.zeros((1, 100)), 0.0, [1.0], [0.01])
    with pytest.raises(DimensionError, match="shapes has shape"):
        track_modes(np.zeros((2, 100)), 10.0, [1.0], [0.01], shapes=np.ones((1, 3)))
    with pytest.raises(DimensionError, match="reference_damping"):
        track_modes(np.zeros((1, 100)), 10.0, [1.0, 2.0], [0.01])
    [e] = track_modes(np.zeros((1, 20)), 10.0, [1.0], [0.01])  # too short: no estimate
    assert not e.valid
    assert "periods" in e.reason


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


def _driven_mode(
    f_hz: float, zeta: float, duration_s: float, fs: float, seed: int, noise: float
) -> tuple[np.ndarray, np.ndarray]:
    """A mode driven by a known white input ``u`` and unknown forcing ``noise`` times as large."""
    rng = np.random.default_rng(seed)
    w = 2 * np.pi * f_hz
    Ac = np.array([[0.0, 1.0], [-(w**2), -2 * zeta * w]])
    Ad = scipy.linalg.expm(Ac / fs)
    N = int(duration_s * fs)
    u = rng.standard_normal(N)
    drive = u + noise * rng.standard_normal(N)
    x = np.zeros(2)
    pos = np.empty(N)
    for k in range(N):
        pos[k] = x[0]
        x = Ad @ x
        x[1] += drive[k]
    y = pos / pos.std()
    return y[None, :] + 1e-3 * rng.standard_normal((1, N)), u[None, :]


def test_known_drive_is_fitted_below_the_output_only_limit() -> None:
    """With the drive known (ARX) the estimate beats sqrt(zeta / (2 pi f T)); its sigma holds."""
    fs, T, f0, zeta = 5.0, 300.0, 0.6, 0.005
    est = []
    for seed in range(8):
        y, u = _driven_mode(f0, zeta, T, fs, seed, noise=0.1)
        [e] = track_modes(y, fs, [f0 * 1.005], [zeta], u=u)
        assert e.method == "arx"
        est.append(e)
    limit = frequency_uncertainty(f0, zeta, T)
    f = np.array([e.frequency_hz for e in est])
    fit = np.median([e.fit_frequency_sigma_hz for e in est])
    assert fit < limit / 5
    # the scatter over seeds agrees with the fit's covariance (8 seeds: within a factor 2.5)
    assert fit / 2.5 < f.std(ddof=1) < 2.5 * fit
    assert abs(f.mean() - f0) < 4 * fit
    assert all(0.5 * zeta < e.damping_ratio < 2 * zeta for e in est)
    assert all(e.frequency_sigma_hz == pytest.approx(limit, rel=0.3) for e in est)


def test_zero_or_absent_drive_falls_back_to_outputs_only() -> None:
    y, u = _driven_mode(0.6, 0.005, 300.0, 5.0, 0, noise=0.1)
    [a] = track_modes(y, 5.0, [0.6], [0.005])
    [b] = track_modes(y, 5.0, [0.6], [0.005], u=np.zeros_like(u))
    assert a.method == b.method == "whittle"
    # the outputs-only path says why it was taken (the modes frame shows it)
    assert a.path == "no coil signals: the outputs alone"
    assert "coil signals are constant" in b.path
    assert a.frequency_hz == pytest.approx(b.frequency_hz)
    # the Whittle fit's own sigma: the output-only limit, a little above it (finite band)
    assert a.frequency_sigma_hz < a.fit_frequency_sigma_hz < 3 * a.frequency_sigma_hz
    assert a.best_frequency_sigma_hz == a.fit_frequency_sigma_hz
    with pytest.raises(DimensionError, match=f"u has {u.shape[1] - 1} samples, expected"):
        track_modes(y, 5.0, [0.6], [0.005], u=u[:, :-1])
    with pytest.raises(DimensionError, match="u has a non-finite sample at channel 0, index 0"):
        track_modes(y, 5.0, [0.6], [0.005], u=np.full_like(u, np.nan))


def test_read_only_inputs_are_accepted() -> None:
    """Memory-mapped recordings and cached arrays are read-only: the tracker must not write."""
    y, u = _driven_mode(0.6, 0.005, 300.0, 5.0, 1, noise=0.1)
    y.setflags(write=False)
    u.setflags(write=False)
    shapes = np.ones((1, 1), dtype=complex)
    shapes.setflags(write=False)
    ref = np.array([0.6])
    ref.setflags(write=False)
    [a] = track_modes(y, 5.0, ref, ref * 0 + 0.005, shapes=shapes, u=u)
    [b] = track_modes(y, 5.0, ref, ref * 0 + 0.005, shapes=shapes)
    assert a.valid
    assert b.valid


def test_cached_filters_are_read_only_and_still_used() -> None:
    """The demo once failed with "buffer source array is read-only" in sosfilt.

    scipy's sosfilt refuses read-only second-order sections; the tracker's filter cache is
    read-only (shared by every call), so the tracker must hand scipy a copy.
    """
    import scipy.signal

    from observer import _track_arx

    sos = _track_arx._filters(10.0, 2.0, 0.1)
    assert not sos.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        scipy.signal.sosfilt(sos, np.ones((1, 100)), axis=1)  # the error, reproduced
    y, u = _driven_mode(0.6, 0.005, 300.0, 5.0, 4, noise=0.1)
    y.setflags(write=False)
    first = track_modes(y, 5.0, [0.6], [0.005], u=u)
    again = track_modes(y, 5.0, [0.6], [0.005], u=u)  # the cached (read-only) filter
    assert first[0].valid
    assert first[0].method == "arx"  # the input-output path is the one that filters
    assert again[0].frequency_hz == first[0].frequency_hz


def _operated_mode(
    f_hz: float, zeta: float, gain: float, duration_s: float, fs: float, seed: int
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """One mode, white forcing, LVDT-like noise; ``gain`` > 0 closes a velocity-damping loop.

    The correction ``u_k = -gain (y_k - y_(k-1)) fs`` (a backward-difference velocity of the
    noisy readout) is applied by a zero-order hold, as the simulator's loops are. Returns the
    readout ``(1, N)``, the corrections ``(1, N)`` and the mode as operated: frequency and
    damping of the closed-loop pole (eigenvalues of the loop over ``[q, dq/dt, y_(k-1)]``).
    """
    rng = np.random.default_rng(seed)
    w = 2 * np.pi * f_hz
    Ac = np.array([[0.0, 1.0], [-(w**2), -2 * zeta * w]])
    M = scipy.linalg.expm(np.block([[Ac, np.array([[0.0], [1.0]])], [np.zeros((1, 3))]]) / fs)
    Ad, Bd = M[:2, :2], M[:2, 2]
    N = int(duration_s * fs)
    forcing = rng.standard_normal(N)
    x = np.zeros(2)
    y = np.empty(N)
    u = np.zeros(N)
    prev = 0.0
    noise = 1e-3 * rng.standard_normal(N) * math.sqrt(fs)
    for k in range(N):
        y[k] = x[0] * 1e3 + noise[k]  # readout in "mm": the noise is small beside the mode
        u[k] = -gain * (y[k] - prev) * fs / 1e3
        prev = y[k]
        x = Ad @ x + Bd * u[k]
        x[1] += forcing[k] / math.sqrt(fs)
    # closed loop, noise-free: x+ = Ad x + Bd u, u = -g fs (q - q_prev)
    g = gain * fs
    A_cl = np.zeros((3, 3))
    A_cl[:2, :2] = Ad - g * np.outer(Bd, [1.0, 0.0])
    A_cl[:2, 2] = g * Bd
    A_cl[2, 0] = 1.0
    z = np.linalg.eigvals(A_cl)
    s = np.log(z[np.argmax(z.imag)]) * fs
    return y[None, :], u[None, :], float(abs(s) / (2 * np.pi)), float(-s.real / abs(s))


@pytest.mark.slow
@pytest.mark.parametrize(("gain", "label"), [(0.0, "open"), (0.25, "closed")])
def test_ambient_scatter_within_the_bound(gain: float, label: str) -> None:
    """A physics known answer: over many windows the outputs-only tracker is unbiased and
    scatters within 1.5 times sqrt(zeta / (2 pi f T)), zeta the damping as operated.

    Closed, the corrections are handed over as ``u`` (as the server does); they are the
    loop's, a function of the readout, so the tracker fits the outputs and reports the
    operated resonance (the loop moves its damping from 0.02 to about 0.07).
    """
    fs, T, n_win, f0, zeta = 4.0, 250.0, 40, 0.4, 0.02
    y, u, f_op, z_op = _operated_mode(f0, zeta, gain, T * n_win, fs, seed=11)
    if gain > 0:
        assert 0.05 < z_op < 0.1  # the loop is closed: Q about 7, as the IP's loops do
    n = int(T * fs)
    est = [
        track_modes(
            y[:, k * n : (k + 1) * n], fs, [f0 * 1.01], [zeta], u=u[:, k * n : (k + 1) * n]
        )[0]
        for k in range(n_win)
    ]
    assert all(e.valid and e.method == "whittle" for e in est), label
    f = np.array([e.frequency_hz for e in est])
    bound = frequency_uncertainty(f_op, z_op, T)
    assert f.std(ddof=1) < 1.5 * bound, (label, f.std(ddof=1) / bound)
    assert abs(f.mean() - f_op) < 3 * bound / math.sqrt(n_win), (label, f.mean() / f_op - 1)
    # each estimate's own sigma (the Whittle Fisher information) describes the scatter
    fit = np.median([e.fit_frequency_sigma_hz for e in est])
    assert fit / 1.5 < f.std(ddof=1) < 1.5 * fit
    assert np.median([e.damping_ratio for e in est]) == pytest.approx(z_op, rel=0.15)


def test_untracked_modes_say_why() -> None:
    """A pole pair the model calls overdamped, and a mode the data do not hold."""
    y = _modes([(0.5, 0.01)], np.array([[1.0]]), 400.0, 10.0, seed=5)
    damped, absent, present = track_modes(y, 10.0, [0.2, 1.6, 0.5], [0.5, 0.01, 0.01])
    assert not damped.valid
    assert "overdamped" in damped.reason
    assert not absent.valid
    assert absent.reason  # no peak at 1.6 Hz: it says so instead of fitting the noise
    assert present.valid
    assert present.reason == ""


def test_corrections_of_a_closed_loop_are_not_fitted_as_drives() -> None:
    """Closed-loop corrections are a function of the readout: an ARX on them is biased.

    The tracker sees that the outputs explain the inputs and fits the outputs alone; an
    external drive of the same size keeps the input-output fit.
    """
    y, u, f_op, _ = _operated_mode(0.4, 0.02, 0.25, 1000.0, 4.0, seed=3)
    [e] = track_modes(y, 4.0, [0.4], [0.02], u=u)
    assert e.method == "whittle"
    assert "loops' corrections" in e.path
    assert abs(e.frequency_hz - f_op) < 4 * e.frequency_sigma_hz
    y2, u2 = _driven_mode(0.6, 0.005, 300.0, 5.0, 0, noise=0.1)
    [d] = track_modes(y2, 5.0, [0.6], [0.005], u=u2)
    assert d.method == "arx"
    assert d.path == ""
