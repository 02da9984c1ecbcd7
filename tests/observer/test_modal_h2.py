"""observer.modal_h2_norms: each mode's share of the input-output response."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
import scipy.linalg as la

from observer import StateSpaceModel, modal_form, modal_h2_norms


def _plant(rng: np.random.Generator, dt: float = 0.02) -> StateSpaceModel:
    """Three damped oscillators and a real pole, 2 inputs, 3 outputs, in mixed coordinates."""
    blocks = []
    for f, z in ((0.3, 0.02), (0.9, 0.05), (2.1, 0.01)):
        w = 2 * np.pi * f
        s = complex(-z * w, w * np.sqrt(1 - z**2))
        p = np.exp(s * dt)
        blocks.append(np.array([[p.real, p.imag], [-p.imag, p.real]]))
    blocks.append(np.array([[0.9]]))
    A = la.block_diag(*blocks)
    n = A.shape[0]
    T = rng.standard_normal((n, n)) + 3 * np.eye(n)
    B, C = rng.standard_normal((n, 2)), rng.standard_normal((3, n))
    return StateSpaceModel(
        T @ A @ np.linalg.inv(T), T @ B, C @ np.linalg.inv(T), np.ones((3, 2)), dt
    )


def test_each_mode_norm_is_control_h2_norm_of_its_block() -> None:
    mm = modal_form(_plant(np.random.default_rng(0)))
    norms = modal_h2_norms(mm)
    assert norms.shape == (len(mm.modes),) == (4,)
    for mode, h2 in zip(mm.modes, norms, strict=True):
        st = list(mode.states)
        sys = ct.ss(mm.model.A[np.ix_(st, st)], mm.model.B[st], mm.model.C[:, st], 0, mm.model.dt_s)
        assert h2 == pytest.approx(ct.norm(sys, p=2), rel=1e-9)


def test_norm_is_the_impulse_response_energy_and_coordinate_free() -> None:
    m = _plant(np.random.default_rng(1))
    mm = modal_form(m)
    norms = modal_h2_norms(mm)
    # the defining sum: ||G_i||_2^2 = sum_k ||C_i A_i^k B_i||_F^2 (0.9^k and the modes'
    # |z|^k decay: 20000 terms leave < 1e-12 of the tail)
    for mode, h2 in zip(mm.modes, norms, strict=True):
        st = list(mode.states)
        Ai, Bi, Ci = mm.model.A[np.ix_(st, st)], mm.model.B[st], mm.model.C[:, st]
        X, energy = Bi.copy(), 0.0
        for _ in range(20000):
            energy += float(np.sum((Ci @ X) ** 2))
            X = Ai @ X
        assert h2 == pytest.approx(np.sqrt(energy), rel=1e-8)
    # the modes' scaling changes their states, not their share of the response
    np.testing.assert_allclose(modal_h2_norms(modal_form(m, scaling="none")), norms, rtol=1e-8)


def test_a_mode_on_the_unit_circle_has_no_norm() -> None:
    A = np.array([[np.cos(0.1), np.sin(0.1)], [-np.sin(0.1), np.cos(0.1)]])
    mm = modal_form(StateSpaceModel(A, [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]], 0.02))
    assert np.isnan(modal_h2_norms(mm)).all()
