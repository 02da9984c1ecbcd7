"""compare_loops: the LQG against a reference controller on the design model."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as la
import scipy.signal as sig
from lqg_plant import plant_model

from observer import (
    ControllerDesignError,
    DimensionError,
    StateSpaceModel,
    compare_loops,
    tune_lqg,
)
from recordings.sim import DampingLoops, closed_loop_modes, damping_loops, superattenuator_plant

DT = 0.02


def oscillator(f_hz: float = 0.5, zeta: float = 0.01) -> StateSpaceModel:
    """A lightly damped oscillator (ZOH at 50 Hz), force in, position out, with its K."""
    w = 2 * math.pi * f_hz
    Ac = np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]])
    Bc = np.array([[0.0], [1.0]])
    E = la.expm(np.block([[Ac, Bc], [np.zeros((1, 3))]]) * DT)
    A, B = E[:2, :2], E[:2, 2:]
    C = np.array([[1.0, 0.0]])
    P = la.solve_discrete_are(A.T, C.T, 1e-2 * B @ B.T + 1e-8 * np.eye(2), np.eye(1) * 1e-4)
    R = C @ P @ C.T + 1e-4
    return StateSpaceModel(A, B, C, np.zeros((1, 1)), DT, K=A @ P @ C.T / R, noise_covariance=R)


def _velocity_damper(gain: float, dt_s: float = DT) -> StateSpaceModel:
    """u = -gain * w_c s / (s + w_c) y, bilinear at the model's rate (1 Hz corner)."""
    wc = 2 * math.pi
    b, a = sig.bilinear([wc, 0.0], [1.0, wc], fs=1 / dt_s)
    A, B, C, D = sig.tf2ss(-gain * np.asarray(b), a)
    return StateSpaceModel(A, B, C, D, dt_s)


@pytest.fixture(scope="module")
def osc_lqg():
    return tune_lqg(oscillator(0.5, 0.01), {0: 0.2}, [1.0])


def _band_rms_time_domain(sys, sigma: float, band: tuple[float, float], n: int, seed: int):
    """RMS in ``band`` of ``sys`` driven by white noise of std ``sigma`` (FFT brick wall)."""
    e = sigma * np.random.default_rng(seed).standard_normal(n)
    _, y, _ = sig.dlsim(sys, e)
    Y = np.fft.rfft(y[:, 0])
    f = np.fft.rfftfreq(n, DT)
    Y[(f < band[0]) | (f > band[1])] = 0.0
    return float(np.sqrt(np.mean(np.fft.irfft(Y, n) ** 2)))


def test_open_loop_band_rms_matches_a_simulation(osc_lqg):
    md = osc_lqg.design_model
    cmp_ = compare_loops(osc_lqg, _velocity_damper(0.5), band_hz=(0.3, 0.8))
    sigma = float(np.sqrt(md.noise_covariance[0, 0]))
    open_sys = (md.A, md.K, md.C, np.eye(1), DT)
    ref = _band_rms_time_domain(open_sys, sigma, (0.3, 0.8), 400_000, seed=3)
    assert cmp_.rms_open[0] == pytest.approx(ref, rel=0.05)
    # the LQG loop, assembled independently (plant + controller driven by e)
    c = osc_lqg.controller
    A = np.block([[md.A, md.B @ c.C], [c.B @ md.C, c.A]])
    B = np.vstack([md.K, c.B])
    C = np.hstack([md.C, np.zeros((1, c.n_states))])
    ref_lqg = _band_rms_time_domain((A, B, C, np.eye(1), DT), sigma, (0.3, 0.8), 400_000, seed=4)
    assert cmp_.rms_lqg[0] == pytest.approx(ref_lqg, rel=0.05)
    # damping the resonance lowers the band RMS around it
    assert cmp_.rms_lqg[0] < 0.8 * cmp_.rms_open[0]


def test_rms_scales_with_the_innovations():
    m = oscillator(0.5, 0.01)
    big = StateSpaceModel(
        m.A, m.B, m.C, m.D, DT, K=m.K, noise_covariance=4.0 * np.asarray(m.noise_covariance)
    )
    a = compare_loops(tune_lqg(m, {0: 0.2}, [1.0]), _velocity_damper(0.5))
    b = compare_loops(tune_lqg(big, {0: 0.2}, [1.0]), _velocity_damper(0.5))
    np.testing.assert_allclose(b.rms_open, 2 * a.rms_open, rtol=1e-9)
    np.testing.assert_allclose(b.rms_reference, 2 * a.rms_reference, rtol=1e-9)


def test_reference_damping_is_the_simulators_on_its_own_plant():
    plant = superattenuator_plant(0)
    loops = damping_loops(plant)
    Ak, Bk, Ck, Dk = loops.state_space()
    siso = StateSpaceModel(Ak, Bk, Ck, Dk, plant.dt_s)
    model = plant_model(plant)
    ip = [m for m in plant.modes if m.name.startswith("IP-")]
    lqg = tune_lqg(model, {m.index: 0.15 for m in ip}, [1.0, 1.0, 1.0])
    cmp_ = compare_loops(lqg, siso)
    truth = closed_loop_modes(plant, loops)  # the simulator's operated modes
    # the plant's mode order is by frequency, as the design model's table
    for m in plant.modes[:6]:
        got = cmp_.modes[m.index]
        assert got.frequency_hz == pytest.approx(m.frequency_hz, rel=1e-6)
        assert got.reference_damping_ratio == pytest.approx(truth[m.index][1], rel=1e-4)
    for m in ip:
        assert cmp_.modes[m.index].lqg_damping_ratio == pytest.approx(0.15, rel=0.1)
    assert cmp_.reference_stable
    assert cmp_.reference_disk_margin > 1.0  # a collocated damper is very robust


def test_unstable_reference_is_reported_not_raised(osc_lqg):
    cmp_ = compare_loops(osc_lqg, _velocity_damper(-50.0))  # positive velocity feedback
    assert not cmp_.reference_stable
    assert np.all(np.isnan(cmp_.rms_reference))
    assert math.isnan(cmp_.modes[0].reference_damping_ratio)
    assert np.all(np.isfinite(cmp_.rms_lqg))


def test_refusals(osc_lqg):
    with pytest.raises(DimensionError, match="maps 2 sensors"):
        compare_loops(osc_lqg, StateSpaceModel(np.eye(1) * 0.5, np.ones((1, 2)), np.ones((1, 1)),
                                               np.zeros((1, 2)), DT))  # fmt: skip
    with pytest.raises(ControllerDesignError, match="runs at 100 Hz"):
        compare_loops(osc_lqg, _velocity_damper(0.5, dt_s=0.01))
    with pytest.raises(ControllerDesignError, match="Nyquist"):
        compare_loops(osc_lqg, _velocity_damper(0.5), band_hz=(0.1, 30.0))
    with pytest.raises(ControllerDesignError, match="Nyquist"):
        compare_loops(osc_lqg, _velocity_damper(0.5), band_hz=(0.5, 0.1))


def test_damping_loops_reference_is_symmetric_with_la():
    # a sanity check of the helper: DampingLoops' discrete filter is the bilinear damper
    loops = DampingLoops((0.5, 0.5, 0.5), 1.0, 1 / DT)
    Ak, Bk, Ck, Dk = loops.state_space()
    ref = _velocity_damper(0.5)
    z = np.exp(2j * np.pi * 0.3 * DT)
    h1 = (Ck[0, 0] / (z - Ak[0, 0]) * Bk[0, 0]) + Dk[0, 0]
    h2 = (ref.C @ la.solve(z * np.eye(ref.n_states) - ref.A, ref.B) + ref.D)[0, 0]
    assert h1 == pytest.approx(h2, rel=1e-9)
