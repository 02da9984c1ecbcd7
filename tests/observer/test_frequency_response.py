"""Model Bode matrices and the measured (Welch H1) transfer-function estimate."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
import scipy.signal as sig

from observer import (
    DimensionError,
    StateSpaceModel,
    bode_matrix,
    modal_form,
    observer_system,
    to_control,
    transfer_function_estimate,
)


def test_first_order_known_answer():
    a, b, c, d, dt = 0.7, 2.0, 0.5, 0.1, 0.01
    m = StateSpaceModel([[a]], [[b]], [[c]], [[d]], dt)
    f = np.array([0.0, 3.0, 17.0, 50.0])
    z = np.exp(2j * np.pi * f * dt)
    assert np.allclose(bode_matrix(m, f)[0, 0], c * b / (z - a) + d, rtol=1e-13)


def test_bode_matches_python_control(plant_factory, rng):
    m = plant_factory(rng, n_modes=8, n_inputs=2, n_outputs=3, n_real=1)
    f = np.linspace(0.0, 25.0, 400)
    H = bode_matrix(m, f)
    assert H.shape == (3, 2, 400)
    Hct = ct.frequency_response(to_control(m), 2 * np.pi * f).complex
    assert np.abs(H - Hct).max() < 1e-9 * np.abs(Hct).max()


def test_modal_state_response_is_the_observer_driven_by_excitation_and_lvdts(plant_factory, rng):
    m = plant_factory(rng, n_modes=4, n_inputs=1, n_outputs=3)
    f = np.linspace(0.01, 10.0, 60)
    Hm = bode_matrix(m, f, modal_states=True)
    mm = modal_form(m)
    # independent route: observer (4 inputs -> states) with y = G(z) u, then x_modal = T^-1 x
    Ho = bode_matrix(observer_system(mm.model), f)
    G = bode_matrix(mm.model, f)
    n = m.n_states
    Hx = Ho[:n, :1] + np.einsum("ipf,pjf->ijf", Ho[:n, 1:], G)
    assert Hm.shape == (n, 1, 60)
    assert np.abs(Hm - Hx).max() < 1e-8 * np.abs(Hx).max()
    # and each pair's response peaks at its own mode's frequency
    fine = np.linspace(0.01, 6.0, 6000)
    Hf = np.abs(bode_matrix(m, fine, modal_states=True)[:, 0, :])
    for md in mm.modes:
        peak = fine[np.argmax(Hf[md.states[0]])]
        assert peak == pytest.approx(md.frequency_hz, rel=0.05)


def test_bad_frequencies():
    m = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.02)
    with pytest.raises(DimensionError, match="freq_hz must be 1-D"):
        bode_matrix(m, np.ones((2, 2)))
    with pytest.raises(DimensionError, match=r"non-finite|NaN"):
        bode_matrix(m, [1.0, np.nan])
    with pytest.raises(DimensionError, match=">= 0 Hz"):
        bode_matrix(m, [-1.0])


def test_h1_estimate_recovers_a_mimo_system(plant_factory, rng):
    m = plant_factory(rng, n_modes=3, n_inputs=2, n_outputs=2)
    N = 2**15
    u = rng.standard_normal((2, N))
    _, y, _ = sig.dlsim((m.A, m.B, m.C, m.D, m.dt_s), u.T)
    est = transfer_function_estimate(u, y.T, 50.0, nperseg=1024)
    assert est.H.shape == (2, 2, 513)
    assert est.coherence.shape == (2, 513)
    assert est.freq_hz[-1] == pytest.approx(25.0)
    Hm = bode_matrix(m, est.freq_hz)
    band = (est.freq_hz > 0.5) & (est.freq_hz < 20)
    rel = np.abs(est.H - Hm)[..., band] / np.abs(Hm).max(axis=(0, 1))[band]
    assert np.median(rel) < 0.02
    assert np.median(est.coherence[:, band]) > 0.97


def test_coherence_falls_with_output_noise(rng):
    N = 2**16
    u = rng.standard_normal(N)
    noise = 1.0 * rng.standard_normal(N)
    est = transfer_function_estimate(u, 2 * u + noise, 10.0, nperseg=256)
    # y = 2 u + n with var(n) = 1: gamma^2 = 4 / (4 + 1), H = 2 at every frequency
    inner = slice(5, -5)
    assert np.median(est.coherence[0, inner]) == pytest.approx(0.8, abs=0.02)
    assert np.median(est.H[0, 0, inner].real) == pytest.approx(2.0, abs=0.03)


def test_estimate_errors(rng):
    u = rng.standard_normal((1, 100))
    with pytest.raises(DimensionError, match="y has 99 samples, expected 100"):
        transfer_function_estimate(u, u[:, :99], 50.0)
    bad = u.copy()
    bad[0, 3] = np.inf
    with pytest.raises(DimensionError, match="y has a non-finite sample at channel 0, index 3"):
        transfer_function_estimate(u, bad, 50.0)
    with pytest.raises(DimensionError, match="nperseg=200"):
        transfer_function_estimate(u, u, 50.0, nperseg=200)
    with pytest.raises(DimensionError, match="fs_hz"):
        transfer_function_estimate(u, u, 0.0)
