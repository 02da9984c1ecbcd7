"""LQG regulator on the identified model: Riccati, loop, known answer, export, refusals."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
import scipy.linalg as la
import scipy.signal as sig

from observer import (
    ControllerDesignError,
    DimensionError,
    NonRobustLoopError,
    NotObservableError,
    NotStabilizableError,
    ObserverError,
    StateSpaceModel,
    bode_matrix,
    controller_document,
    controller_sections,
    lqg_regulator,
    modal_form,
    resample_controller,
    tune_lqg,
)

DT = 0.02


def oscillator(f_hz: float = 0.5, zeta: float = 0.01, *, with_k: bool = True) -> StateSpaceModel:
    """A lightly damped oscillator (ZOH at 50 Hz) driven by a force, read in position."""
    w = 2 * math.pi * f_hz
    Ac = np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]])
    Bc = np.array([[0.0], [1.0]])
    E = la.expm(np.block([[Ac, Bc], [np.zeros((1, 3))]]) * DT)
    A, B = E[:2, :2], E[:2, 2:]
    C = np.array([[1.0, 0.0]])
    K = R = None
    if with_k:
        P = la.solve_discrete_are(A.T, C.T, 1e-2 * B @ B.T + 1e-8 * np.eye(2), np.eye(1) * 1e-4)
        R = C @ P @ C.T + 1e-4
        K = A @ P @ C.T / R
    return StateSpaceModel(A, B, C, np.zeros((1, 1)), DT, K=K, noise_covariance=R)


@pytest.fixture
def mimo(plant_factory, rng) -> StateSpaceModel:
    return plant_factory(rng, n_modes=3, n_inputs=2, n_outputs=2)


def _regulator_dare_residual(A, B, Q, R, P):
    G = la.solve(R + B.T @ P @ B, B.T @ P @ A)
    return A.T @ P @ A - A.T @ P @ B @ G + Q - P


def test_riccati_matches_scipy_and_residual_is_small(mimo):
    c = lqg_regulator(mimo, [1.0, 0.5, 2.0], [1.0, 2.0])
    md = c.design_model
    P_ref = la.solve_discrete_are(md.A, md.B, c.state_weight, c.effort_weight)
    np.testing.assert_allclose(c.riccati_solution, P_ref, rtol=1e-8, atol=1e-10 * abs(P_ref).max())
    res = _regulator_dare_residual(md.A, md.B, c.state_weight, c.effort_weight, P_ref)
    assert abs(res).max() < 1e-9 * abs(P_ref).max()
    assert c.riccati_residual < 1e-9
    F_ref = la.solve(c.effort_weight + md.B.T @ P_ref @ md.B, md.B.T @ P_ref @ md.A)
    np.testing.assert_allclose(c.regulator_gain, F_ref, rtol=1e-7, atol=1e-10)
    # python-control's slycot path (an independent solver) agrees
    F_sly, _, _ = ct.dlqr(md.A, md.B, c.state_weight, c.effort_weight, method="slycot")
    np.testing.assert_allclose(c.regulator_gain, F_sly, rtol=1e-6, atol=1e-9)


def test_closed_loop_poles_are_the_assembled_loop_and_separate(mimo):
    c = lqg_regulator(mimo, [1.0, 0.5, 2.0], [1.0, 2.0])
    md, k = c.design_model, c.controller
    # assembled by hand: plant x+ = A x + B u, y = C x + D u; controller xc+ = Ak xc + Bk y
    A_cl = np.block([[md.A, md.B @ k.C], [k.B @ md.C, k.A + k.B @ md.D @ k.C]])
    z = np.sort_complex(la.eigvals(A_cl))
    np.testing.assert_allclose(np.sort_complex(c.closed_loop_poles), z, atol=1e-9)
    union = np.concatenate([c.regulator_poles, c.observer_poles])
    np.testing.assert_allclose(np.sort_complex(union), z, atol=1e-7)
    np.testing.assert_allclose(
        np.sort_complex(c.regulator_poles),
        np.sort_complex(la.eigvals(md.A - md.B @ c.regulator_gain)),
        atol=1e-12,
    )
    # the same loop through python-control's feedback (positive: u = K(z) y)
    loop = ct.feedback(ct.ss(md.A, md.B, md.C, md.D, DT), ct.ss(k.A, k.B, k.C, k.D, DT), sign=1)
    np.testing.assert_allclose(np.sort_complex(ct.poles(loop)), z, atol=1e-8)


def test_single_mode_gets_the_damping_its_weight_implies():
    """Known answer: the LQR of an oscillator, solved on its own 2-state form.

    For an oscillator the regulator poles are eig(A - B F) with F from the DARE of the
    modal weights; the tuner reaches the target, and a bigger weight damps more.
    """
    m = oscillator(0.5, 0.01)
    c = tune_lqg(m, {0: 0.2}, 1.0)
    got = c.modes[0].closed_damping_ratio
    assert got == pytest.approx(0.2, rel=0.025)  # the tuner's own stop is tolerance / 4
    # independent: the same weight through control.dlqr on the modal 2-state model
    md = c.design_model
    Q = np.eye(2) * c.modes[0].weight
    _, _, E = ct.dlqr(md.A, md.B, Q, np.eye(1))
    s = np.log(E[np.argmax(E.imag)]) / DT
    assert -s.real / abs(s) == pytest.approx(got, rel=1e-6)
    assert c.modes[0].target_damping == 0.2
    assert c.disk_margin >= 0.5
    # monotone: a tenth of the weight adds less damping, ten times more
    lo = lqg_regulator(m, [c.modes[0].weight / 10], 1.0).modes[0].closed_damping_ratio
    hi = lqg_regulator(m, [c.modes[0].weight * 10], 1.0, min_disk_margin=0).modes[0]
    assert 0.01 < lo < got < hi.closed_damping_ratio


def test_tuner_reaches_every_target_within_tolerance(mimo):
    mm = modal_form(mimo)
    targets = {md.index: min(0.3, 3 * md.damping_ratio) for md in mm.modes[:2]}
    c = tune_lqg(mimo, targets, [1.0, 1.0])
    for i, z in targets.items():
        assert c.modes[i].closed_damping_ratio == pytest.approx(z, rel=0.1)
    assert c.modes[2].weight == 0.0
    assert c.iterations >= 1


def test_disk_margin_against_independent_siso_formula():
    """SISO: alpha = 1 / max |S - T| / 2 from python-control's own frequency response."""
    m = oscillator(0.5, 0.01)
    c = tune_lqg(m, {0: 0.15}, 1.0)
    G = ct.ss(m.A, m.B, m.C, m.D, DT)
    Kc = ct.ss(c.controller.A, c.controller.B, c.controller.C, c.controller.D, DT)
    L = -Kc * G  # negative-feedback loop gain
    w = 2 * np.pi * np.logspace(-4, np.log10(24.9), 20000)
    Lw = np.asarray(ct.frequency_response(L, w).complex).ravel()
    S, T = 1 / (1 + Lw), Lw / (1 + Lw)
    alpha = 1 / np.max(np.abs(S - T) / 2)
    assert c.disk_margin_input == pytest.approx(alpha, rel=2e-3)
    assert c.sensitivity_peak == pytest.approx(np.max(np.abs(S)), rel=2e-3)
    # the disk's promise: 1 + L stays outside the disk, |1 + L| >= 1 / max |S|
    assert np.min(np.abs(1 + Lw)) == pytest.approx(1 / c.sensitivity_peak, rel=2e-3)


def test_export_round_trip_state_space_and_sections(mimo):
    c = lqg_regulator(mimo, [1.0, 0.5, 2.0], [1.0, 2.0])
    k = c.controller
    doc = controller_document(k)
    assert doc["format"] == "modescope.controller/1"
    assert doc["inputs"] == list(mimo.output_names)
    assert doc["outputs"] == list(mimo.input_names)
    back = StateSpaceModel(doc["A"], doc["B"], doc["C"], doc["D"], 1 / doc["sample_rate_hz"])
    f = np.linspace(0.0, 24.0, 300)
    np.testing.assert_allclose(bode_matrix(back, f), bode_matrix(k, f), rtol=1e-12, atol=0)
    secs = controller_sections(k)
    H = bode_matrix(k, f)
    for i in range(k.n_outputs):
        for j in range(k.n_inputs):
            _, h = sig.sosfreqz(secs.sos[i][j], worN=f, fs=secs.sample_rate_hz)
            scale = np.abs(H[i, j]).max()
            assert np.abs(h - H[i, j]).max() < 1e-7 * scale
    pairs = secs.to_document()["pairs"]
    assert len(pairs) == k.n_inputs * k.n_outputs


def test_sections_at_another_rate_follow_the_bilinear_warp(mimo):
    c = lqg_regulator(mimo, [1.0, 0.5, 2.0], [1.0, 2.0])
    k = c.controller
    fs1, fs2 = k.sample_rate_hz, 1000.0
    secs = controller_sections(k, fs2)
    assert secs.sample_rate_hz == fs2
    f2 = np.linspace(0.01, 20.0, 200)
    f1 = fs1 / np.pi * np.arctan(fs2 / fs1 * np.tan(np.pi * f2 / fs2))  # the warped image
    H1 = bode_matrix(k, f1)
    for i in range(k.n_outputs):
        for j in range(k.n_inputs):
            _, h = sig.sosfreqz(secs.sos[i][j], worN=f2, fs=fs2)
            assert np.abs(h - H1[i, j]).max() < 1e-6 * np.abs(H1[i, j]).max()
    again = resample_controller(resample_controller(k, fs2), fs1)
    np.testing.assert_allclose(bode_matrix(again, f1), H1, rtol=1e-7, atol=1e-12)


def test_refuses_a_model_without_k():
    with pytest.raises(ControllerDesignError, match="has no K"):
        lqg_regulator(oscillator(with_k=False), [1.0], 1.0)


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"mode_weights": [1.0, 2.0]}, DimensionError, r"mode_weights has shape \(2,\)"),
        ({"effort_limits": [1.0, 1.0]}, DimensionError, r"effort_limits has shape \(2,\)"),
        ({"mode_weights": [-1.0]}, ControllerDesignError, "finite and >= 0"),
        ({"effort_limits": 0.0}, ControllerDesignError, "finite and positive"),
    ],
)
def test_refuses_weights_of_the_wrong_size_or_sign(kwargs, exc, match):
    args = {"mode_weights": [1.0], "effort_limits": 1.0, **kwargs}
    with pytest.raises(exc, match=match):
        lqg_regulator(oscillator(), args["mode_weights"], args["effort_limits"])


RANGE = r"\(0, 1\]"


@pytest.mark.parametrize(
    ("target", "match"), [(1.5, RANGE), (0.0, RANGE), (-0.1, RANGE), (0.005, "not above")]
)
def test_refuses_a_target_out_of_range(target, match):
    with pytest.raises(ControllerDesignError, match=match):
        tune_lqg(oscillator(zeta=0.01), {0: target}, 1.0)


def test_refuses_no_target_and_no_iterations():
    with pytest.raises(ControllerDesignError, match="empty"):
        tune_lqg(oscillator(), {}, 1.0)
    with pytest.raises(ValueError, match="max_iterations"):
        tune_lqg(oscillator(), {0: 0.2}, 1.0, max_iterations=0)


def test_refuses_an_unknown_mode():
    with pytest.raises(ControllerDesignError, match="not in the model's mode table"):
        tune_lqg(oscillator(), {3: 0.2}, 1.0)


def test_refuses_an_unobservable_model():
    m = oscillator()
    A = la.block_diag(m.A, [[0.9]])
    B = np.vstack([m.B, [[1.0]]])
    C = np.hstack([m.C, [[0.0]]])  # the extra pole is invisible
    K = np.vstack([m.K, [[0.0]]])
    bad = StateSpaceModel(A, B, C, m.D, DT, K=K, noise_covariance=m.noise_covariance)
    with pytest.raises(NotObservableError, match="not observable"):
        lqg_regulator(bad, [1.0, 1.0], 1.0)


def test_refuses_an_unstabilisable_model():
    m = oscillator()
    A = la.block_diag(m.A, [[1.05]])  # unstable, seen by the sensor, not driven by the coil
    B = np.vstack([m.B, [[0.0]]])
    C = np.hstack([m.C, [[1.0]]])
    P = la.solve_discrete_are(A.T, C.T, 1e-3 * np.eye(3), np.eye(1))
    R = C @ P @ C.T + 1.0
    K = A @ P @ C.T / R
    bad = StateSpaceModel(A, B, C, m.D, DT, K=K, noise_covariance=R)
    with pytest.raises(NotStabilizableError, match="not stabilisable"):
        lqg_regulator(bad, [1.0, 0.0], 1.0)


def test_refuses_weights_giving_a_non_robust_loop():
    """Noise off the drive's direction and a heavy weight cost margin (Doyle 1978)."""
    m = oscillator(0.5, 0.01, with_k=False)
    v = np.array([[1.0], [-40.0]])
    P = la.solve_discrete_are(m.A.T, m.C.T, 100.0 * v @ v.T, np.eye(1))
    R = m.C @ P @ m.C.T + 1.0
    mk = StateSpaceModel(m.A, m.B, m.C, m.D, DT, K=m.A @ P @ m.C.T / R, noise_covariance=R)
    gentle = lqg_regulator(mk, [1e2], 1.0, min_disk_margin=1.0)
    heavy = lqg_regulator(mk, [1e6], 1.0, min_disk_margin=0.0)
    assert heavy.disk_margin < 0.95 < gentle.disk_margin
    with pytest.raises(NonRobustLoopError, match=r"disk margin is 0\.88") as info:
        lqg_regulator(mk, [1e6], 1.0, min_disk_margin=1.0)
    assert isinstance(info.value, ObserverError)
    assert isinstance(info.value, ValueError)


def test_refuses_an_unreachable_target():
    with pytest.raises(ControllerDesignError, match="out of reach"):
        tune_lqg(oscillator(), {0: 0.999}, 1.0, max_iterations=5, min_disk_margin=0)
