"""Real modal canonical form and the mode table."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
from hypothesis import given
from hypothesis import settings as hsettings
from hypothesis import strategies as st
from observer_hypothesis import HYPOTHESIS

from observer import (
    NumericalError,
    StateSpaceModel,
    bode_matrix,
    continuous_pole,
    modal_form,
    mode_table,
    to_control,
)


def _oscillator(f_hz: float, zeta: float, dt: float) -> StateSpaceModel:
    """Companion-form realisation of one damped oscillator with discrete poles exp(s dt)."""
    w = 2 * np.pi * f_hz
    s = complex(-zeta * w, w * np.sqrt(1 - zeta**2))
    z = np.exp(s * dt)
    a1, a2 = -2 * z.real, abs(z) ** 2
    A = np.array([[0.0, 1.0], [-a2, -a1]])
    return StateSpaceModel(A, [[0.0], [1.0]], [[1.0, 0.5]], [[0.0]], dt)


def test_single_oscillator_block_frequency_and_damping():
    f, zeta, dt = 1.3, 0.02, 0.02
    m = _oscillator(f, zeta, dt)
    mm = modal_form(m)
    z = np.exp(complex(-zeta * 2 * np.pi * f, 2 * np.pi * f * np.sqrt(1 - zeta**2)) * dt)
    expected = np.array([[z.real, z.imag], [-z.imag, z.real]])
    assert np.allclose(mm.model.A, expected, atol=1e-14)
    (mode,) = mm.modes
    assert mode.frequency_hz == pytest.approx(f, rel=1e-12)
    assert mode.damping_ratio == pytest.approx(zeta, rel=1e-9)
    assert mode.states == (0, 1)
    assert not mode.is_real
    assert mode.pole == pytest.approx(z)


def test_transformation_is_a_similarity(plant_factory, rng):
    m = plant_factory(rng, n_modes=5, n_inputs=2, n_outputs=3, n_real=2)
    mm = modal_form(m)
    T = mm.T
    assert np.abs(m.A @ T - T @ mm.model.A).max() < 1e-12 * np.abs(m.A).max() * np.linalg.cond(T)
    assert np.allclose(m.C @ T, mm.model.C)
    assert np.allclose(T @ mm.model.B, m.B)
    assert np.allclose(T @ mm.model.K, m.K)
    assert np.array_equal(mm.model.D, m.D)


def test_blocks_sorted_by_frequency_with_real_poles(plant_factory, rng):
    m = plant_factory(rng, n_modes=4, n_real=2)
    mm = modal_form(m)
    A = mm.model.A
    freqs = [md.frequency_hz for md in mm.modes]
    assert freqs == sorted(freqs)
    assert sum(md.is_real for md in mm.modes) == 2
    covered = sorted(i for md in mm.modes for i in md.states)
    assert covered == list(range(m.n_states))
    mask = np.zeros_like(A, dtype=bool)
    for md in mm.modes:
        idx = np.array(md.states)
        mask[np.ix_(idx, idx)] = True
        if len(idx) == 2:
            blk = A[np.ix_(idx, idx)]
            assert blk[0, 0] == blk[1, 1]
            assert blk[0, 1] == -blk[1, 0]
            assert blk[0, 1] > 0
    assert np.all(A[~mask] == 0.0)


def test_frequency_damping_from_continuous_pole(plant_factory, rng):
    m = plant_factory(rng, n_modes=3, mix=False)
    for md in mode_table(m):
        s = np.log(md.pole) / m.dt_s
        assert md.frequency_hz == pytest.approx(abs(s) / (2 * np.pi), rel=1e-12)
        assert md.damping_ratio == pytest.approx(-s.real / abs(s), rel=1e-9)
    assert continuous_pole(1.0, 0.02)[:2] == (0.0, 0.0)


def test_modal_form_leaves_bode_unchanged(plant_factory, rng):
    m = plant_factory(rng, n_modes=6, n_inputs=2, n_outputs=3, n_real=1)
    f = np.linspace(0.0, 20.0, 300)
    H0 = bode_matrix(m, f)
    H1 = bode_matrix(modal_form(m).model, f)
    assert np.abs(H1 - H0).max() < 1e-9 * np.abs(H0).max()


def test_matches_python_control_modal_form(plant_factory, rng):
    m = plant_factory(rng, n_modes=4, n_outputs=2)
    sysm, _ = ct.canonical_form(to_control(m), "modal")
    ours = modal_form(m).model
    ev_ct = np.sort_complex(np.linalg.eigvals(np.asarray(sysm.A)))
    ev_ours = np.sort_complex(np.linalg.eigvals(ours.A))
    assert np.allclose(ev_ct, ev_ours, atol=1e-12)
    f = np.linspace(0.01, 10, 50)
    Hct = ct.frequency_response(sysm, 2 * np.pi * f).complex.reshape(m.n_outputs, 1, -1)
    assert np.allclose(bode_matrix(ours, f), Hct, rtol=1e-8, atol=1e-10 * np.abs(Hct).max())


@pytest.mark.parametrize("scaling", ["balanced", "unit_output", "none"])
def test_scalings(plant_factory, rng, scaling):
    m = plant_factory(rng, n_modes=3, n_inputs=1, n_outputs=3)
    mm = modal_form(m, scaling=scaling)
    BK = np.hstack([mm.model.B, mm.model.K])
    for md in mm.modes:
        k = int(np.argmax(np.abs(md.shape)))
        assert md.shape[k].imag == pytest.approx(0.0, abs=1e-12 * abs(md.shape[k]))
        assert md.shape[k].real > 0
        bnorm = np.linalg.norm(BK[list(md.states)])
        if scaling == "balanced":
            assert bnorm == pytest.approx(np.linalg.norm(md.shape), rel=1e-8)
        elif scaling == "unit_output":
            assert np.linalg.norm(md.shape) == pytest.approx(1.0, rel=1e-10)


def test_repeated_poles_are_handled():
    one = _oscillator(0.5, 0.01, 0.02)
    A = np.kron(np.eye(2), one.A)
    B = np.array([[0.0], [1.0], [0.0], [2.0]])
    C = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 1.0, 0.0]])
    m = StateSpaceModel(A, B, C, np.zeros((2, 1)), 0.02)
    mm = modal_form(m)
    assert [md.frequency_hz for md in mm.modes] == pytest.approx([0.5, 0.5], rel=1e-9)
    f = np.linspace(0.1, 2, 40)
    assert np.allclose(bode_matrix(mm.model, f), bode_matrix(m, f), rtol=1e-8, atol=1e-10)


def test_defective_pole_is_refused():
    A = np.array([[0.9, 1.0], [0.0, 0.9]])  # a Jordan block
    m = StateSpaceModel(A, [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], 0.02)
    with pytest.raises(NumericalError, match="defective"):
        modal_form(m)


def test_mode_shape_at_outputs(plant_factory, rng):
    m = plant_factory(rng, n_modes=2, n_outputs=3)
    mm = modal_form(m)
    for md in mm.modes:
        i, j = md.states
        assert np.allclose(md.shape, mm.model.C[:, i] + 1j * mm.model.C[:, j])


@hsettings(HYPOTHESIS)
@given(seed=st.integers(0, 2**32 - 1), n_modes=st.integers(1, 8), n_real=st.integers(0, 2))
def test_modal_form_property(plant_factory, seed, n_modes, n_real):
    r = np.random.default_rng(seed)
    m = plant_factory(r, n_modes=n_modes, n_real=n_real, n_outputs=2)
    mm = modal_form(m)
    assert len(mm.modes) == n_modes + n_real
    f = np.linspace(0.0, 25.0, 64)
    H0 = bode_matrix(m, f)
    assert np.abs(bode_matrix(mm.model, f) - H0).max() < 1e-8 * np.abs(H0).max()
