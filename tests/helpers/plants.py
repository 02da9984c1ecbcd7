"""Test plants with known modes, and one-to-one mode matching, shared by the test packages.

ARCHITECTURE.md example 6: identified models are compared by matched modes, one to one
(``scipy.optimize.linear_sum_assignment``), never by their A matrices.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as la
import scipy.signal as sig
from scipy.optimize import linear_sum_assignment

from observer.types import StateSpaceModel

__all__ = ["match", "match_nearest", "modal_plant", "poles_hz", "simulate"]


def modal_plant(
    rng: np.random.Generator,
    f_hz: list[float],
    zeta: list[float],
    *,
    n_inputs: int = 1,
    n_outputs: int = 2,
    dt_s: float = 0.05,
    real_poles_per_s: tuple[float, ...] = (),
) -> StateSpaceModel:
    """Continuous modal blocks (and real poles), zero-order hold at dt_s."""
    blocks = []
    for f, z in zip(f_hz, zeta, strict=True):
        w = 2 * np.pi * f
        s, wd = -z * w, w * np.sqrt(1 - z**2)
        blocks.append(np.array([[s, wd], [-wd, s]]))
    blocks += [np.array([[-a]]) for a in real_poles_per_s]
    Ac = la.block_diag(*blocks)
    n = Ac.shape[0]
    Bc = rng.standard_normal((n, n_inputs))
    C = rng.standard_normal((n_outputs, n))
    aug = np.zeros((n + n_inputs, n + n_inputs))
    aug[:n, :n], aug[:n, n:] = Ac, Bc
    E = la.expm(aug * dt_s)
    return StateSpaceModel(
        A=E[:n, :n], B=E[:n, n:], C=C, D=np.zeros((n_outputs, n_inputs)), dt_s=dt_s
    )


def simulate(
    model: StateSpaceModel,
    u: np.ndarray,
    rng: np.random.Generator,
    *,
    process_std: float = 0.0,
    noise_rel: float = 0.0,
) -> np.ndarray:
    """y (p, N) from u (m, N), at rest at k = 0; process noise enters through B."""
    n, _m = model.B.shape
    w = process_std * rng.standard_normal(u.shape)
    _, y, _ = sig.dlsim((model.A, model.B, model.C, model.D, model.dt_s), (u + w).T, x0=np.zeros(n))
    y = np.asarray(y).T
    if noise_rel > 0:
        y = y + noise_rel * y.std(axis=1, keepdims=True) * rng.standard_normal(y.shape)
    return y


def poles_hz(model: StateSpaceModel) -> tuple[np.ndarray, np.ndarray]:
    """Frequency (Hz) and damping ratio of each upper-half-plane pole."""
    z = la.eigvals(model.A)
    s = np.log(z.astype(complex)) / model.dt_s
    s = s[s.imag > 1e-9]
    return np.abs(s) / (2 * np.pi), -s.real / np.abs(s)


def match(
    f_true: list[float], z_true: list[float], model: StateSpaceModel
) -> tuple[np.ndarray, np.ndarray]:
    """Relative frequency and damping errors of the one-to-one nearest identified modes."""
    f_id, z_id = poles_hz(model)
    ft, zt = np.asarray(f_true), np.asarray(z_true)
    cost = np.abs(f_id[None, :] - ft[:, None]) / ft[:, None]
    rows, cols = linear_sum_assignment(cost)
    fe = np.full(len(ft), np.inf)
    ze = np.full(len(ft), np.inf)
    fe[rows] = np.abs(f_id[cols] - ft[rows]) / ft[rows]
    ze[rows] = np.abs(z_id[cols] - zt[rows]) / zt[rows]
    return fe, ze


def match_nearest(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pair the values of ``a`` and ``b`` one to one, least total distance (complex allowed)."""
    cost = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(cost)
    return a[r], b[c]
