"""Mode matching across two models: the MAC's known answers, a permutation recovered,
the gate, and the assignment against a brute-force search."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.linalg as la

from observer import (
    DimensionError,
    Mode,
    StateSpaceModel,
    match_modes,
    modal_assurance,
    modal_form,
)


def _plant(
    f_hz: list[float],
    zeta: list[float],
    shapes: np.ndarray,
    rng: np.random.Generator,
    *,
    dt_s: float = 0.02,
) -> StateSpaceModel:
    """Continuous modal blocks with the given output shape per mode (real, one column per
    mode on the block's first state), ZOH at dt_s, then mixed by a random similarity."""
    blocks, cols = [], []
    p = shapes.shape[0]
    for k, (f, z) in enumerate(zip(f_hz, zeta, strict=True)):
        w = 2 * np.pi * f
        s, wd = -z * w, w * np.sqrt(1 - z**2)
        blocks.append(np.array([[s, wd], [-wd, s]]))
        cols += [shapes[:, k], np.zeros(p)]
    Ac = la.block_diag(*blocks)
    n = Ac.shape[0]
    Bc = rng.standard_normal((n, 2))
    aug = np.zeros((n + 2, n + 2))
    aug[:n, :n], aug[:n, n:] = Ac, Bc
    E = la.expm(aug * dt_s)
    T = rng.standard_normal((n, n)) + 3 * np.eye(n)
    Ti = np.linalg.inv(T)
    C = np.column_stack(cols)
    return StateSpaceModel(
        A=Ti @ E[:n, :n] @ T, B=Ti @ E[:n, n:], C=C @ T, D=np.zeros((p, 2)), dt_s=dt_s
    )


def test_mac_known_answers() -> None:
    rng = np.random.default_rng(1)
    a = rng.standard_normal((3, 5)) + 1j * rng.standard_normal((3, 5))
    # equal up to a complex factor: 1; orthogonal: 0; a zero shape: 0 with everything
    assert np.allclose(np.diag(modal_assurance(a, (2 - 3j) * a)), 1.0)
    e = np.eye(4, dtype=complex)
    assert np.allclose(modal_assurance(e, e), np.eye(4))
    assert modal_assurance(np.zeros((1, 5)), a).tolist() == [[0.0, 0.0, 0.0]]
    # real shapes: MAC is the squared cosine of the angle between them
    x, y = rng.standard_normal(6), rng.standard_normal(6)
    cos2 = (x @ y) ** 2 / ((x @ x) * (y @ y))
    assert modal_assurance(x[None], y[None])[0, 0] == pytest.approx(cos2, rel=1e-12)


def test_mac_refuses_shapes_at_different_outputs() -> None:
    with pytest.raises(DimensionError, match="3 outputs and shapes_b 4"):
        modal_assurance(np.ones((2, 3)), np.ones((2, 4)))
    with pytest.raises(DimensionError, match="non-finite"):
        modal_assurance(np.array([[np.nan, 1.0]]), np.ones((1, 2)))


# five modes; 1 and 2 are 2 % apart and swap their order in the copy, so frequency alone
# pairs them wrongly and only the shapes tell them apart
F_A = [0.3, 1.00, 1.02, 2.5, 4.0]
F_B_TRUE = [0.303, 1.027, 1.005, 2.48, 4.05]  # the copy's frequency of each mode of A


def _shapes(rng: np.random.Generator, n: int, p: int) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.standard_normal((p, n)))
    return Q  # orthonormal columns: distinct shapes


def test_matching_recovers_a_permutation_of_shifted_modes() -> None:
    rng = np.random.default_rng(7)
    shapes = _shapes(rng, 5, 6)
    zeta = [0.02, 0.01, 0.015, 0.03, 0.05]
    a = _plant(F_A, zeta, shapes, rng)
    perm = [3, 0, 4, 2, 1]  # the copy lists mode perm[k] of A as its k-th block
    b = _plant(
        [F_B_TRUE[i] for i in perm],
        [1.1 * zeta[i] for i in perm],
        shapes[:, perm] + 0.05 * rng.standard_normal((6, 5)),
        rng,
    )
    ma, mb = modal_form(a).modes, modal_form(b).modes
    assert len(ma) == len(mb) == 5
    res = match_modes(ma, mb)
    # modal_form sorts by frequency: A's mode i is F_A[i]; in B mode 1 and 2 swap places
    expected = {0: 0, 1: 2, 2: 1, 3: 3, 4: 4}
    assert {p.a: p.b for p in res.pairs} == expected
    assert res.unmatched_a == res.unmatched_b == ()
    for p in res.pairs:
        assert p.mac > 0.95
        assert p.frequency_b_hz == pytest.approx(F_B_TRUE[p.a], rel=1e-9)
        assert p.damping_difference == pytest.approx(0.1 * p.damping_a, rel=1e-6)
    # nearest frequency alone would have paired 1.00 with 1.005: the shapes decide here
    near, far = (abs(mb[j].frequency_hz - ma[1].frequency_hz) for j in (1, 2))
    assert near < far


def test_a_model_matches_itself() -> None:
    rng = np.random.default_rng(3)
    a = _plant(F_A, [0.02] * 5, _shapes(rng, 5, 6), rng)
    modes = modal_form(a).modes
    res = match_modes(modes, modes)
    assert [(p.a, p.b) for p in res.pairs] == [(i, i) for i in range(5)]
    assert all(p.mac == pytest.approx(1.0, abs=1e-12) for p in res.pairs)
    assert all(p.cost == pytest.approx(0.0, abs=1e-12) for p in res.pairs)


def _mode(index: int, f: float, shape: list[complex], *, real: bool = False) -> Mode:
    return Mode(
        index=index,
        frequency_hz=f,
        damping_ratio=1.0 if real else 0.02,
        pole=0.5 + (0j if real else 0.5j),
        states=(2 * index,) if real else (2 * index, 2 * index + 1),
        shape=np.asarray(shape, dtype=complex),
    )


def test_gate_leaves_modes_without_a_partner() -> None:
    a = [_mode(0, 1.0, [1, 0, 0]), _mode(1, 2.0, [0, 1, 0]), _mode(2, 3.0, [1, 1, 1], real=True)]
    # b: mode 0 like a's 0; an orthogonal shape at a's 2 Hz (MAC 0: cost 1 > 0.3); a pair
    # where a has a real pole (never paired); a mode at 9 Hz nobody has
    b = [
        _mode(0, 1.01, [2, 0, 0]),
        _mode(1, 2.0, [0, 0, 1]),
        _mode(2, 3.0, [1, 1, 1]),
        _mode(3, 9.0, [0, 1, 0]),
    ]
    res = match_modes(a, b)
    assert [(p.a, p.b) for p in res.pairs] == [(0, 0)]
    assert res.unmatched_a == (1, 2)
    assert res.unmatched_b == (1, 2, 3)
    assert np.isinf(res.cost[2, 2])
    # a wider gate pairs a's 2 Hz mode with the same shape at 9 Hz (cost 7/9 + 0) rather
    # than with the orthogonal shape at 2 Hz (cost 0 + 1), and never the real pole
    wide = match_modes(a, b, max_cost=1.5)
    assert [(p.a, p.b) for p in wide.pairs] == [(0, 0), (1, 3)]
    assert wide.pairs[1].cost == pytest.approx(7 / 9)
    assert 2 in wide.unmatched_a


def test_a_spurious_mode_far_away_is_no_pair_by_default() -> None:
    # the n4sid model of the simulator's plant 3: chain-ty4 (0.5956 Hz) missed, a spurious
    # 0.4589 Hz mode of a similar yaw shape (MAC 0.8) instead; 23 % apart, they are two
    # modes, not one that moved
    a = [_mode(0, 0.4821, [0.0, 0.1, 1]), _mode(1, 0.5956, [0.0, 0.0, 1])]
    b = [_mode(0, 0.4818, [0.0, 0.1, 1]), _mode(1, 0.4589, [0.0, 0.5, 1])]
    res = match_modes(a, b)
    assert [(p.a, p.b) for p in res.pairs] == [(0, 0)]
    assert res.unmatched_a == (1,)
    assert res.unmatched_b == (1,)
    assert res.mac[1, 1] == pytest.approx(0.8, rel=1e-12)
    assert res.cost[1, 1] == pytest.approx((0.5956 - 0.4589) / 0.5956 + 0.2, rel=1e-12)
    # a loose gate finds partners for all, crossing them (0.175 + 0.200 < 0.0006 + 0.430):
    # why the gate is tied to what a true pair costs
    loose = match_modes(a, b, max_cost=0.5)
    assert [(p.a, p.b) for p in loose.pairs] == [(0, 1), (1, 0)]


def test_common_outputs_select_the_compared_entries() -> None:
    a = [_mode(0, 1.0, [1, 0, 5])]  # the third output is one b lacks
    b = [_mode(0, 1.0, [0, 1])]  # b's outputs in another order
    res = match_modes(a, b, outputs_a=[0, 1], outputs_b=[1, 0])
    assert res.pairs[0].mac == pytest.approx(1.0)
    with pytest.raises(DimensionError, match="out of range"):
        match_modes(a, b, outputs_a=[0, 3], outputs_b=[0, 1])
    with pytest.raises(DimensionError, match="max_cost"):
        match_modes(a, b, max_cost=0.0)


def _brute_force(cost: np.ndarray, gate: float) -> float:
    """Least total cost over every partial one-to-one matching (unmatched at gate / 2)."""
    na, nb = cost.shape
    best = np.inf
    for k in range(min(na, nb) + 1):
        for rows in itertools.combinations(range(na), k):
            for cols in itertools.permutations(range(nb), k):
                total = sum(cost[r, c] for r, c in zip(rows, cols, strict=True))
                best = min(best, total + gate / 2 * (na + nb - 2 * k))
    return float(best)


@pytest.mark.parametrize("seed", range(6))
def test_assignment_is_optimal_against_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    na, nb = int(rng.integers(1, 5)), int(rng.integers(1, 5))

    def modes(n: int) -> list[Mode]:
        f = rng.uniform(0.5, 1.5, n)
        return [_mode(i, float(f[i]), list(rng.standard_normal(3))) for i in range(n)]

    a, b = modes(na), modes(nb)
    gate = 0.6
    res = match_modes(a, b, max_cost=gate)
    total = sum(p.cost for p in res.pairs) + gate / 2 * (
        len(res.unmatched_a) + len(res.unmatched_b)
    )
    assert total == pytest.approx(_brute_force(np.asarray(res.cost), gate), abs=1e-12)
    assert len(res.pairs) + len(res.unmatched_a) == na
    assert len(res.pairs) + len(res.unmatched_b) == nb
