"""Loops of :mod:`observer.lqg`: feedback interconnection, pole matching, disk margins.

Private: the public boundary (:mod:`observer.lqg`) validates; these helpers trust their
inputs.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from .frequency import bode_matrix
from .types import ComplexArray, FloatArray, StateSpaceModel

__all__ = [
    "continuous_poles",
    "disk_margin",
    "feedback_matrix",
    "match_poles",
    "robustness_grid",
    "sensitivities",
    "upper_poles",
]


def feedback_matrix(plant: StateSpaceModel, ctrl: StateSpaceModel) -> FloatArray:
    """State matrix of ``plant`` under ``u = ctrl(y)`` over ``[x_plant, x_ctrl]``.

    ``y = C x + D u`` and ``u = Ck xk + Dk y``; the algebraic loop is solved with
    ``(I - D Dk)^-1`` (Skogestad & Postlethwaite 2005, sec. 4.1.7, p. 146).
    """
    A, B, C, D = plant.A, plant.B, plant.C, plant.D
    Ak, Bk, Ck, Dk = ctrl.A, ctrl.B, ctrl.C, ctrl.D
    p = C.shape[0]
    E = np.linalg.inv(np.eye(p) - D @ Dk)  # y = E (C x + D Ck xk)
    Cy = np.hstack([E @ C, E @ D @ Ck])
    Cu = np.hstack([np.zeros((Ck.shape[0], A.shape[0])), Ck]) + Dk @ Cy
    top = np.hstack([A, np.zeros((A.shape[0], Ak.shape[0]))]) + B @ Cu
    bottom = np.hstack([np.zeros((Ak.shape[0], A.shape[0])), Ak]) + Bk @ Cy
    return np.vstack([top, bottom])


def continuous_poles(z: ComplexArray, dt_s: float) -> ComplexArray:
    """``s = ln z / dt`` of discrete poles (a pole at the origin maps far to the left)."""
    mag = np.maximum(np.abs(z), 1e-300)
    return np.asarray((np.log(mag) + 1j * np.angle(z)) / dt_s, dtype=np.complex128)


def match_poles(s_open: ComplexArray, s_closed: ComplexArray) -> list[int]:
    """Index into ``s_closed`` of the pole each open-loop pole moved to (one to one).

    Both sets hold one pole per mode (upper half plane or real). The cost is
    ``|ln(s_cl / s_ol)|``, which weighs a frequency ratio and a change of damping alike at
    every frequency; the Hungarian assignment makes it one to one.
    """
    cost = np.abs(np.log(s_closed[None, :] / s_open[:, None]))
    r, c = linear_sum_assignment(cost)
    out = [0] * s_open.size
    for i, j in zip(r, c, strict=True):
        out[int(i)] = int(j)
    return out


def upper_poles(z: ComplexArray) -> ComplexArray:
    """One pole of each pair (positive imaginary part) and every real pole."""
    return z[z.imag >= -1e-12 * np.maximum(1.0, np.abs(z))]


def robustness_grid(dt_s: float, poles: ComplexArray, n: int = 1500) -> FloatArray:
    """Frequencies (Hz) where the sensitivity is evaluated: a log grid plus the poles' own.

    The peak of a lightly damped loop sits near a closed-loop pole's frequency; adding
    those (and a few neighbours at +-damping) keeps a grid from stepping over it.
    """
    nyq = 0.5 / dt_s
    grid = np.logspace(-4, np.log10(0.999 * nyq), n)
    s = continuous_poles(poles, dt_s)
    w = np.abs(s)
    keep = (w > 0) & (w / (2 * np.pi) < 0.999 * nyq)
    f0 = w[keep] / (2 * np.pi)
    zeta = np.clip(-s.real[keep] / w[keep], 0.0, 1.0)
    extra = [f0 * (1 + k * zeta) for k in (-1.0, -0.5, 0.0, 0.5, 1.0)]
    f = np.concatenate([grid, *extra])
    return np.unique(f[(f > 0) & (f < nyq)])


def sensitivities(
    plant: StateSpaceModel, ctrl: StateSpaceModel, freq_hz: FloatArray
) -> tuple[ComplexArray, ComplexArray]:
    """Input and output sensitivities ``(I + L)^-1``, ``(n_freq, m, m)`` and ``(n_freq, p, p)``.

    With positive feedback ``u = Kc y`` the negative-feedback loop gains are
    ``L_in = -Kc G`` (broken at the coils) and ``L_out = -G Kc`` (at the sensors).
    """
    G = np.moveaxis(bode_matrix(plant, freq_hz), -1, 0)  # (F, p, m)
    Kc = np.moveaxis(bode_matrix(ctrl, freq_hz), -1, 0)  # (F, m, p)
    m, p = G.shape[2], G.shape[1]
    S_in = np.linalg.inv(np.eye(m) - Kc @ G)
    S_out = np.linalg.inv(np.eye(p) - G @ Kc)
    return np.asarray(S_in, dtype=np.complex128), np.asarray(S_out, dtype=np.complex128)


def disk_margin(S: ComplexArray) -> tuple[float, float]:
    """Symmetric disk margin and the sensitivity peak from ``S`` on a grid, ``(F, k, k)``.

    ``alpha = 1 / max_w sigma_max(S - I / 2)`` (Seiler, Packard & Gahinet 2020, "An
    introduction to disk margins", IEEE Control Systems 40(5), eq. 12, p. 86, skew 0;
    with ``sigma_max`` the margin holds for any full complex perturbation of all loops at
    once, a lower bound of the loop-at-a-time margins). Returns ``(alpha, max sigma(S))``.
    """
    k = S.shape[1]
    sv = np.linalg.svd(S - 0.5 * np.eye(k), compute_uv=False)[:, 0]
    peak = float(np.linalg.svd(S, compute_uv=False)[:, 0].max())
    return float(1.0 / sv.max()), peak
