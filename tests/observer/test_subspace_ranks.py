"""Residue ranks under coloured residuals, and the order by held-out validation."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig
from plants import modal_plant, simulate

import observer.subspace as subspace
from observer import IdentificationError, n4sid
from observer._order import _choose_order
from observer._realisation import _effective_samples, _ranks_pay

# --------------------------------------------------------------------------- effective samples


def test_effective_samples_of_white_and_ar1_residuals_match_bartlett() -> None:
    # oracle: N_eff = N / sum_k rho_k^2 = N (1 - a^2) / (1 + a^2) for an AR(1) series
    rng = np.random.default_rng(3)
    N = 200_000
    white = rng.standard_normal((N, 1))
    a = 0.9
    ar = sig.lfilter([1.0], [1.0, -a], rng.standard_normal(N))[:, None]
    n_eff = _effective_samples((np.hstack([white, ar]),))
    assert n_eff[0] == pytest.approx(N, rel=0.05)
    assert n_eff[1] == pytest.approx(N * (1 - a**2) / (1 + a**2), rel=0.1)
    # segments add their effective samples
    two = _effective_samples((white[: N // 2], white[N // 2 :]))
    assert two[0] == pytest.approx(N, rel=0.05)


def test_ranks_pay_only_for_a_gain_above_their_price() -> None:
    rng = np.random.default_rng(1)
    e = rng.standard_normal((2, 5000))
    pays, why = _ranks_pay([e * 1.001], [e], extra=4)
    assert not pays
    assert "do not pay" in why
    pays, why = _ranks_pay([e * 2.0], [e], extra=4)
    assert pays
    assert "gain" in why


# --------------------------------------------------------------------------- coloured residuals


def _ground_driven(seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    # eight classically damped modes (rank-one residues), three measured inputs and a
    # fourth, unmeasured one (ground motion) that drives the same modes; identified at
    # orders below eight, the residual is lightly damped motion: the ground-driven
    # response and the modes above the order, coloured at and near every mode
    rng = np.random.default_rng(seed)
    f = [0.12, 0.3, 0.45, 0.8, 1.1, 1.6, 2.2, 3.1]
    zeta = [0.01, 0.008, 0.006, 0.005, 0.005, 0.004, 0.004, 0.003]
    plant = modal_plant(rng, f, zeta, n_inputs=4, n_outputs=3)
    u = rng.standard_normal((3, n))
    w = rng.standard_normal((1, n))
    y = simulate(plant, np.vstack([u, w]), rng, noise_rel=0.01)
    return u, y


@pytest.mark.parametrize(("seed", "order"), [(0, 8), (0, 12), (1, 8)])
def test_coloured_residuals_of_missing_and_ground_driven_modes_keep_rank_one(
    seed: int, order: int
) -> None:
    # counted as white samples, these residuals made one residue rank 2 in each case
    # (10, 14 and 10 states) for 0.02 points of fit
    u, y = _ground_driven(seed, 40_000)
    res = n4sid(u, y, dt_s=0.05, order=order)
    assert res.model.n_states == order, res.steps
    ranks = next(s for s in res.steps if s.startswith("residues"))
    assert "effective samples" in ranks


def test_rank_one_on_request_and_a_bad_choice_is_refused() -> None:
    rng = np.random.default_rng(7)
    plant = modal_plant(
        rng, [1.0, 1.0, 2.3], [0.01, 0.01, 0.02], n_inputs=2, n_outputs=3, dt_s=0.05
    )
    u = rng.standard_normal((2, 8000))
    y = simulate(plant, u, rng, noise_rel=0.01)
    default = n4sid(u, y, dt_s=0.05, order=4)
    one = n4sid(u, y, dt_s=0.05, order=4, residue_ranks="one")
    assert default.model.n_states == 6  # the repeated 1 Hz mode keeps rank 2 by default
    assert one.model.n_states == 4
    assert one.fit_percent.mean() < default.fit_percent.mean() - 5.0
    with pytest.raises(IdentificationError, match="residue_ranks"):
        n4sid(u, y, dt_s=0.05, order=4, residue_ranks="two")  # type: ignore[arg-type]


# --------------------------------------------------------------------------- order by validation


def test_a_doubtful_bauer_order_falls_back_to_held_out_validation(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    rng = np.random.default_rng(12)
    plant = modal_plant(rng, [0.3, 0.8, 1.9], [0.02, 0.01, 0.03], n_outputs=3, dt_s=0.05)
    u = rng.standard_normal((1, 6000))
    y = simulate(plant, u, rng, process_std=0.1, noise_rel=0.02)

    def doubtful(
        ud: list[np.ndarray], yd: list[np.ndarray], n_cap: int
    ) -> tuple[int, str, np.ndarray, np.ndarray, int, bool]:
        _, _, cc, crit, i, _ = _choose_order(ud, yd, n_cap)
        return 1, "Bauer: minimum at order 0, doubtful", cc, crit, i, True

    monkeypatch.setattr(subspace, "_choose_order", doubtful)
    res = n4sid(u, y, dt_s=0.05, order=None)
    assert res.order_reason.startswith("simulation fit on held-out data"), res.order_reason
    assert "Bauer" in res.order_reason  # what the first criterion said is kept
    assert not any("doubtful" in w for w in res.warnings)
    # three modes: the validation needs at least their six states to fit within 3 points
    assert 6 <= res.order <= 12
    given = n4sid(u, y, dt_s=0.05, order=6)
    assert res.fit_percent.mean() >= given.fit_percent.mean() - 3.0
