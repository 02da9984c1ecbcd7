"""n4sid's reported figures describe the returned model; units; data it must not be fooled by."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io as sio
import scipy.signal as sig
from plants import modal_plant, simulate

from observer import IdentificationError, n4sid
from observer.types import StateSpaceModel

DAISY = Path(__file__).resolve().parents[3] / "shared" / "data" / "daisy"


def sim_fit(model: StateSpaceModel, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Independent oracle: scipy's dlsim from rest, each output's mean residual removed."""
    _, ys, _ = sig.dlsim((model.A, model.B, model.C, model.D, model.dt_s), u.T)
    e = y - np.asarray(ys).T
    e -= e.mean(axis=1, keepdims=True)
    ref = np.linalg.norm(y - y.mean(axis=1, keepdims=True), axis=1)
    out: np.ndarray = 100.0 * (1.0 - np.linalg.norm(e, axis=1) / ref)
    return out


def pred_fit(model: StateSpaceModel, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Independent oracle: the plain predictor recursion from rest."""
    assert model.K is not None
    x = np.zeros(model.A.shape[0])
    e = np.empty_like(y)
    for k in range(y.shape[1]):
        e[:, k] = y[:, k] - model.C @ x - model.D @ u[:, k]
        x = model.A @ x + model.B @ u[:, k] + model.K @ e[:, k]
    e -= e.mean(axis=1, keepdims=True)
    ref = np.linalg.norm(y - y.mean(axis=1, keepdims=True), axis=1)
    out: np.ndarray = 100.0 * (1.0 - np.linalg.norm(e, axis=1) / ref)
    return out


@pytest.fixture(scope="module")
def case() -> tuple[np.ndarray, np.ndarray, float]:
    rng = np.random.default_rng(12)
    plant = modal_plant(rng, [0.3, 0.8, 1.9], [0.02, 0.01, 0.03], n_outputs=3, dt_s=0.05)
    u = rng.standard_normal((1, 6000))
    y = simulate(plant, u, rng, process_std=0.3, noise_rel=0.02)
    return u, y, plant.dt_s


def test_reported_fits_are_the_returned_models_own(
    case: tuple[np.ndarray, np.ndarray, float],
) -> None:
    u, y, dt = case
    res = n4sid(u, y, dt_s=dt, order=6)
    np.testing.assert_allclose(res.fit_percent, sim_fit(res.model, u, y), atol=1e-6)
    np.testing.assert_allclose(res.prediction_fit_percent, pred_fit(res.model, u, y), atol=1e-6)
    # K is kept only when it predicts better than the output-error model (K = 0)
    assert np.mean(res.prediction_fit_percent) >= np.mean(res.fit_percent) - 1e-9
    assert any("kept" in s for s in res.steps)
    assert any("chosen" in s for s in res.steps)


def test_a_gain_that_would_predict_worse_than_none_is_not_returned() -> None:
    # no process noise and no output noise: the output-error model is exact and any
    # gain fitted to its tiny residual can only add error
    rng = np.random.default_rng(3)
    plant = modal_plant(rng, [0.5, 1.3], [0.02, 0.02], n_outputs=2, dt_s=0.05)
    u = rng.standard_normal((1, 4000))
    y = simulate(plant, u, rng)
    res = n4sid(u, y, dt_s=plant.dt_s, order=4)
    assert np.mean(res.prediction_fit_percent) >= np.mean(res.fit_percent) - 1e-9
    assert res.fit_percent.min() > 99.0


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_rescaling_time_gives_the_same_model_in_scaled_units(
    case: tuple[np.ndarray, np.ndarray, float], scale: float
) -> None:
    u, y, dt = case
    a = n4sid(u, y, dt_s=dt, order=6)
    b = n4sid(u, y, dt_s=dt * scale, order=6)
    assert b.model.dt_s == pytest.approx(dt * scale)
    assert b.decimation == a.decimation
    assert b.horizon == a.horizon
    assert b.band_hz == pytest.approx(a.band_hz / scale, rel=1e-9)
    # the discrete model is the same: same poles, same Markov parameters, same fits
    za = np.sort_complex(np.linalg.eigvals(a.model.A))
    zb = np.sort_complex(np.linalg.eigvals(b.model.A))
    np.testing.assert_allclose(zb, za, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(b.model.D, a.model.D, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(b.model.C @ b.model.B, a.model.C @ a.model.B, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(b.fit_percent, a.fit_percent, atol=1e-6)
    np.testing.assert_allclose(b.prediction_fit_percent, a.prediction_fit_percent, atol=1e-6)


# --------------------------------------------------------------------------- bad data


def test_constant_output_is_refused(case: tuple[np.ndarray, np.ndarray, float]) -> None:
    u, y, dt = case
    y2 = y.copy()
    y2[1] = 3.0
    with pytest.raises(IdentificationError, match="output channel 1 is constant"):
        n4sid(u, y2, dt_s=dt, order=4)


def test_constant_input_duplicated_output_short_and_coloured_inputs_are_warned(
    case: tuple[np.ndarray, np.ndarray, float],
) -> None:
    u, y, dt = case
    u2 = np.vstack([u, np.zeros_like(u)])
    y2 = np.vstack([y, 2.0 * y[0] + 1.0])
    res = n4sid(u2, y2, dt_s=dt, order=6)
    assert any("input 1 is constant" in w for w in res.warnings)
    assert any("output 3 is a copy of output 0" in w for w in res.warnings)
    assert np.max(np.abs(res.model.B[:, 1])) <= 1e-12 * np.max(np.abs(res.model.B[:, 0]))
    short = n4sid(u[:, :600], y[:, :600], dt_s=dt, order=4)
    assert any("only 600 samples" in w for w in short.warnings)
    b, a = sig.butter(4, 0.02)
    slow = sig.lfilter(b, a, u, axis=1)
    rng = np.random.default_rng(1)
    ys = simulate(modal_plant(rng, [0.1], [0.05], dt_s=dt), slow, rng, noise_rel=0.01)
    res = n4sid(slow, ys, dt_s=dt, order=2)
    assert any("far from white" in w for w in res.warnings)
    clean = n4sid(u, y, dt_s=dt, order=6)
    assert clean.warnings == ()


# --------------------------------------------------------------------------- order choice


def test_order_none_survives_saturated_canonical_correlations() -> None:
    # many low-noise outputs: the canonical correlations of all 16 states are 1 to four
    # decimals, where Bauer's criterion alone rises from n = 0 and returns 1 state
    rng = np.random.default_rng(5)
    f = [0.2, 0.45, 0.7, 1.0, 1.3, 1.7, 2.1, 2.6]
    plant = modal_plant(rng, f, [0.02] * len(f), n_outputs=20, dt_s=0.05)
    u = rng.standard_normal((1, 2500))
    y = simulate(plant, u, rng, noise_rel=1e-4)
    res = n4sid(u, y, dt_s=plant.dt_s, order=None, refine=False)
    assert res.canonical_correlations is not None
    assert "saturated" in res.order_reason
    assert res.order >= 2 * len(f), res.order_reason


# --------------------------------------------------------------------------- real data


def daisy(name: str) -> np.ndarray:
    path = DAISY / f"{name}.mat"
    d = np.asarray(sio.loadmat(str(path))[name], dtype=np.float64)
    out: np.ndarray = sig.detrend(d, axis=0)
    return out


def test_robot_arm_reported_fit_is_the_models_and_the_floors_hold() -> None:
    # DaISy 96-009, the SLICOT demo's protocol: first half to estimate, order 4
    d = daisy("robot_arm_dat")
    u, y = d[:, :1].T, d[:, 1:].T
    ne = u.shape[1] // 2
    res = n4sid(u[:, :ne], y[:, :ne], dt_s=1.0, order=4)
    est = sim_fit(res.model, u[:, :ne], y[:, :ne])
    assert np.all(est >= res.fit_percent - 1.0)
    # the whole record simulated from rest, scored on the validation half
    _, ys, _ = sig.dlsim((res.model.A, res.model.B, res.model.C, res.model.D, 1.0), u.T)
    ys = np.asarray(ys).T
    ref = np.linalg.norm(y[:, ne:] - y[:, ne:].mean())
    assert 100 * (1 - np.linalg.norm(y[:, ne:] - ys[:, ne:]) / ref) >= 84.0
    assert any("far from white" in w for w in res.warnings)  # a periodic sine sweep


# --------------------------------------------------------------------------- residue ranks


def test_a_repeated_mode_keeps_a_full_rank_residue_and_says_why() -> None:
    # two modes at one pole with independent shapes (a symmetric structure): one pole of
    # order 4 stands for both, and its 3x2 residue has rank 2; rank one would lose one
    rng = np.random.default_rng(7)
    plant = modal_plant(
        rng, [1.0, 1.0, 2.3], [0.01, 0.01, 0.02], n_inputs=2, n_outputs=3, dt_s=0.05
    )
    u = rng.standard_normal((2, 8000))
    y = simulate(plant, u, rng, noise_rel=0.01)
    res = n4sid(u, y, dt_s=0.05, order=4, residue_ranks="data")
    assert res.model.n_states == 6  # the 1 Hz pair twice, the 2.3 Hz pair once
    ranks = next(s for s in res.steps if s.startswith("residues"))
    assert "1 keep more" in ranks
    assert "rank 2" in ranks
    assert "chi2" in ranks
    assert res.fit_percent.min() > 98.0
    np.testing.assert_allclose(res.fit_percent, sim_fit(res.model, u, y), atol=1e-6)
    # what rank one would have returned: the second singular value of the residue lost
    z = np.linalg.eigvals(res.model.A)
    assert np.sum(np.abs(z - z[np.argmin(np.abs(np.angle(z) - 2 * np.pi * 0.05))]) < 1e-9) == 2


def test_well_separated_classically_damped_modes_keep_rank_one_residues() -> None:
    rng = np.random.default_rng(7)
    plant = modal_plant(
        rng, [0.6, 1.3, 2.3], [0.01, 0.02, 0.02], n_inputs=2, n_outputs=3, dt_s=0.05
    )
    u = rng.standard_normal((2, 8000))
    y = simulate(plant, u, rng, process_std=0.2, noise_rel=0.01)
    res = n4sid(u, y, dt_s=0.05, order=6)
    assert res.model.n_states == 6
    assert any("rank one for all 3 modes" in s for s in res.steps)


def test_outputs_the_model_does_not_explain_are_warned() -> None:
    rng = np.random.default_rng(4)
    u = rng.standard_normal((1, 4000))
    y = rng.standard_normal((2, 4000))  # not driven by u, white: nothing to identify
    res = n4sid(u, y, dt_s=0.05, order=None)
    assert any("output 0 is almost unexplained" in w for w in res.warnings), res.warnings
    assert any("output 1 is almost unexplained" in w for w in res.warnings)


def test_an_order_criterion_lowest_at_no_state_is_called_doubtful() -> None:
    from observer._order import _pick_order

    # correlations falling slowly from just below 1 (none saturated): every state costs
    # more than it lowers the criterion, which is lowest at n = 0
    cc = np.linspace(0.9992, 0.95, 60)
    n, reason, crit, doubtful = _pick_order(cc, 2, 2, 945, 60, 40)
    assert doubtful
    assert n == 1
    assert int(np.argmin(crit)) == 0
    assert "doubtful" in reason
    # saturated correlations are explained: the minimum is taken above them
    sat = np.concatenate([np.full(10, 0.99999), np.linspace(0.9, 0.1, 50)])
    n, reason, _, doubtful = _pick_order(sat, 2, 2, 945, 60, 40)
    assert not doubtful
    assert n >= 10
    assert "saturated" in reason
