"""Shared plants of the observer tests (hypothesis settings live in each module)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
import scipy.linalg as la

from observer import StateSpaceModel


def lightly_damped_plant(
    rng: np.random.Generator,
    *,
    n_modes: int = 4,
    n_inputs: int = 1,
    n_outputs: int = 3,
    dt_s: float = 0.02,
    n_real: int = 0,
    mix: bool = True,
    with_kalman: bool = True,
) -> StateSpaceModel:
    """A stable discrete plant of lightly damped modes (0.05-5 Hz, damping 0.5-10 %).

    Continuous real-modal blocks, zero-order-hold discretised (expm of the augmented
    matrix), then mixed by a random well-conditioned similarity so that the A matrix is
    not already modal. K and the innovation covariance come from the DARE.
    """
    f = np.sort(rng.uniform(0.05, 5.0, n_modes))
    zeta = rng.uniform(0.005, 0.1, n_modes)
    blocks = []
    for fi, zi in zip(f, zeta, strict=True):
        w = 2 * np.pi * fi
        s, wd = -zi * w, w * np.sqrt(1 - zi**2)
        blocks.append(np.array([[s, wd], [-wd, s]]))
    blocks += [np.array([[-rng.uniform(0.5, 5.0)]]) for _ in range(n_real)]
    Ac = la.block_diag(*blocks)
    n = Ac.shape[0]
    Bc = rng.standard_normal((n, n_inputs))
    C = rng.standard_normal((n_outputs, n))
    aug = np.zeros((n + n_inputs, n + n_inputs))
    aug[:n, :n], aug[:n, n:] = Ac, Bc
    E = la.expm(aug * dt_s)
    A, B = E[:n, :n], E[:n, n:]
    D = 0.1 * rng.standard_normal((n_outputs, n_inputs))
    if mix:
        Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
        T = Q @ np.diag(rng.uniform(0.5, 2.0, n))
        Ti = np.linalg.inv(T)
        A, B, C = Ti @ A @ T, Ti @ B, C @ T
    K = R = None
    if with_kalman:
        Qn = 1e-3 * (B @ B.T) + 1e-6 * np.eye(n)
        Rn = 1e-2 * np.eye(n_outputs)
        P = la.solve_discrete_are(A.T, C.T, Qn, Rn)
        R = C @ P @ C.T + Rn
        K = A @ P @ C.T @ np.linalg.inv(R)
        R = 0.5 * (R + R.T)
    return StateSpaceModel(A, B, C, D, dt_s, K=K, noise_covariance=R)


@pytest.fixture
def plant_factory() -> Callable[..., StateSpaceModel]:
    return lightly_damped_plant


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20110901)
