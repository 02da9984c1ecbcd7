"""Gramians, Hankel singular values and the observability verdict."""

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
    controllability_gramian,
    hankel_singular_values,
    observability,
    observability_gramian,
    spectral_radius,
    to_control,
)


def test_lyapunov_residuals_vanish(plant_factory, rng):
    m = plant_factory(rng, n_modes=6, n_inputs=2, n_outputs=3, n_real=1)
    Wc = controllability_gramian(m)
    Wo = observability_gramian(m)
    rc = m.A @ Wc @ m.A.T + m.B @ m.B.T - Wc
    ro = m.A.T @ Wo @ m.A + m.C.T @ m.C - Wo
    assert np.abs(rc).max() < 1e-10 * np.abs(Wc).max()
    assert np.abs(ro).max() < 1e-10 * np.abs(Wo).max()
    assert np.allclose(Wc, Wc.T)
    assert np.linalg.eigvalsh(Wc).min() > -1e-10 * np.abs(Wc).max()


def test_diagonal_system_closed_form():
    a = np.array([0.9, -0.5, 0.3])
    b = np.array([[1.0], [2.0], [-1.0]])
    c = np.array([[0.5, 1.0, 2.0]])
    m = StateSpaceModel(np.diag(a), b, c, np.zeros((1, 1)), 0.1)
    den = 1.0 - np.outer(a, a)
    assert np.allclose(controllability_gramian(m), np.outer(b, b) / den, rtol=1e-12)
    assert np.allclose(observability_gramian(m), np.outer(c, c) / den, rtol=1e-12)


def test_first_order_hsv_known_answer():
    # sigma = |b c| / (1 - a^2) for x+ = a x + b u, y = c x (Wc Wo is a scalar)
    m = StateSpaceModel([[0.8]], [[2.0]], [[1.5]], [[0.0]], 1.0)
    assert hankel_singular_values(m)[0] == pytest.approx(3.0 / 0.36, rel=1e-12)


def test_gramians_and_hsv_match_python_control(plant_factory, rng):
    m = plant_factory(rng, n_modes=5, n_inputs=1, n_outputs=3)
    sys = to_control(m)
    Wc, Wo = ct.gram(sys, "c"), ct.gram(sys, "o")
    assert np.allclose(controllability_gramian(m), Wc, rtol=1e-8, atol=1e-10 * np.abs(Wc).max())
    assert np.allclose(observability_gramian(m), Wo, rtol=1e-8, atol=1e-10 * np.abs(Wo).max())
    oracle = np.sort(np.sqrt(np.abs(np.linalg.eigvals(Wc @ Wo))))[::-1]
    hsv = hankel_singular_values(m)
    assert np.all(np.diff(hsv) <= 0)
    assert np.allclose(hsv, oracle, rtol=1e-6, atol=1e-9 * oracle[0])


@hsettings(HYPOTHESIS)
@given(seed=st.integers(0, 2**32 - 1), n_modes=st.integers(1, 6))
def test_hsv_invariant_under_similarity(plant_factory, seed, n_modes):
    r = np.random.default_rng(seed)
    m = plant_factory(r, n_modes=n_modes, n_inputs=2, n_outputs=2, with_kalman=False)
    T = r.standard_normal((m.n_states, m.n_states)) + 3 * np.eye(m.n_states)
    # the Lyapunov solves of a lightly damped plant (|lambda| ~ 0.999) after a similarity
    # of condition cond(T) lose about eps cond(T)^2 / (1 - |lambda|^2): with cond(T) <= 1e3
    # 3000 random cases stayed within 8e-6 relative (cond 1e4 reached 3e-5)
    if np.linalg.cond(T) > 1e3:
        T = np.eye(m.n_states) * 2.0
    h1, h2 = hankel_singular_values(m), hankel_singular_values(m.similarity(T))
    assert np.allclose(h1, h2, rtol=1e-5, atol=1e-9 * h1[0])


def test_unstable_model_has_no_gramian():
    m = StateSpaceModel([[1.01, 0.0], [0.0, 0.5]], [[1.0], [1.0]], [[1.0, 1.0]], [[0.0]], 0.02)
    assert spectral_radius(m) == pytest.approx(1.01)
    with pytest.raises(NumericalError, match="not stable"):
        observability_gramian(m)
    with pytest.raises(NumericalError, match="spectral radius"):
        controllability_gramian(m)
    with pytest.raises(NumericalError):
        hankel_singular_values(m)
    rep = observability(m)
    assert rep.observable
    assert rep.detectable
    assert rep.gramian == "finite n-step"


def test_pbh_finds_unobservable_pole_and_detectability():
    A = np.diag([0.9, 0.5])
    B = np.ones((2, 1))
    C = np.array([[1.0, 0.0]])  # the pole at 0.5 never reaches the output
    rep = observability(StateSpaceModel(A, B, C, np.zeros((1, 1)), 0.02))
    assert not rep.observable
    assert rep.detectable
    assert rep.unobservable_poles == (pytest.approx(0.5),)
    assert rep.rank == 1
    assert rep.condition_number == float("inf")
    A2 = np.diag([0.9, 1.2])  # now the hidden pole is unstable: not detectable
    rep2 = observability(StateSpaceModel(A2, B, C, np.zeros((1, 1)), 0.02))
    assert not rep2.observable
    assert not rep2.detectable


def test_observable_plant_report(plant_factory, rng):
    m = plant_factory(rng, n_modes=4)
    rep = observability(m)
    assert rep.observable
    assert rep.detectable
    assert rep.rank == m.n_states
    ev = np.linalg.eigvalsh(observability_gramian(m))
    assert rep.condition_number == pytest.approx(ev[-1] / ev[0], rel=1e-6)
    assert rep.pbh_margins.shape == (m.n_states,)
    assert rep.pbh_margins.min() > 1e-9


@pytest.mark.parametrize("svd_max", [0, 1000])
def test_pbh_paths_agree_on_a_large_model(plant_factory, rng, monkeypatch, svd_max):
    import observer.gramians as gm

    monkeypatch.setattr(gm, "PBH_SVD_MAX_ORDER", svd_max)
    m = plant_factory(rng, n_modes=36, n_outputs=2, mix=False, with_kalman=False)
    C = np.array(m.C)
    C[:, 10:12] = 0.0  # mode 5 (states 10, 11) never reaches the outputs
    hidden = StateSpaceModel(m.A, m.B, C, m.D, m.dt_s)
    rep = observability(hidden)
    assert not rep.observable
    assert rep.detectable
    z = np.linalg.eigvals(m.A[10:12, 10:12])
    assert sorted(rep.unobservable_poles, key=lambda w: w.imag) == pytest.approx(
        sorted(z, key=lambda w: w.imag)
    )
    assert observability(m).observable
