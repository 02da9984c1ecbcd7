"""Pole estimators of the mode tracker with known drives: ARX, and the feedback test.

Private to :mod:`observer.tracking`, which prepares each mode's filtered, decimated window
and matches the poles found here to the reference modes.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from .types import ComplexArray, FloatArray

__all__ = ["arx_poles", "feedback_share", "pole_sigma"]


def feedback_share(U: FloatArray, Y: FloatArray, lags: int = 6) -> float:
    """Share of the inputs' variance that the outputs' present and past explain, as feedback.

    A least-squares FIR of each input on ``y_k .. y_(k-lags)`` of every output, and one on
    ``y_(k+1) .. y_(k+lags)``: the corrections of closed damping loops are a filter of the
    readouts' present and past (share near 1), while the outputs follow an external drive
    (its future responses explain it better than its past, even for a band-limited drive
    whose past the outputs show). Returns the past share (variance-weighted, in [0, 1])
    when it beats the future one, else 0.
    """
    p, N = Y.shape
    if 4 * p * (2 * lags + 1) >= N:
        return 0.0

    def share(shift: int) -> float:
        n = N - 2 * lags
        Phi = np.column_stack(
            [Y[c, lags + shift - j : lags + shift - j + n] for c in range(p) for j in range(lags)]
        )
        T = U[:, lags : lags + n].T
        theta, *_ = np.linalg.lstsq(Phi, T, rcond=None)
        resid = float(np.sum((T - Phi @ theta) ** 2))
        total = float(np.sum((T - T.mean(axis=0)) ** 2))
        return 0.0 if total <= 0 else max(0.0, 1.0 - resid / total)

    past, future = share(0), share(lags)  # y_k .. y_(k-lags+1) against y_(k+lags) .. y_(k+1)
    return past if past > future else 0.0


def arx_poles(
    x: FloatArray, U: FloatArray, order: int
) -> tuple[ComplexArray, FloatArray, FloatArray]:
    """Poles of a least-squares ARX(order, order) fit of ``x`` driven by ``U``, and their spread.

    ``A(q) x = sum_j B_j(q) u_j + e`` with ``A`` and every ``B_j`` of degree ``order``
    (Ljung 1999, eq. 4.7 and 7.34, pp. 81 and 204). Returns the poles, the parameter
    covariance ``sigma_e^2 (Phi^T Phi)^-1`` of the ``order`` AR coefficients (Ljung 1999,
    eq. 9.17, p. 284) and the AR coefficients ``a`` (``x_k = sum a_j x_{k-j} + ...``).
    """
    n = x.size
    m = U.shape[0]
    n_par = order * (1 + m) + m
    if n <= 3 * n_par:
        return np.zeros(0, dtype=np.complex128), np.zeros((0, 0)), np.zeros(0)
    cols = [x[order - j - 1 : n - j - 1] for j in range(order)]
    for k in range(m):
        cols += [U[k, order - j : n - j] for j in range(order + 1)]
    Phi = np.column_stack(cols)
    scale = np.sqrt(np.mean(Phi * Phi, axis=0))
    scale[scale == 0] = 1.0
    Phi = Phi / scale
    target = x[order:]
    # normal equations (columns scaled to unit RMS, a whisker of ridge for rank-deficient
    # drives): one Cholesky solve instead of an SVD, and the inverse is the covariance
    G = Phi.T @ Phi
    G[np.diag_indices_from(G)] += 1e-9 * float(np.trace(G)) / G.shape[0]
    try:
        cho = scipy.linalg.cho_factor(G)
    except np.linalg.LinAlgError:
        return np.zeros(0, dtype=np.complex128), np.zeros((0, 0)), np.zeros(0)
    theta = scipy.linalg.cho_solve(cho, Phi.T @ target)
    resid = target - Phi @ theta
    dof = max(1, target.size - Phi.shape[1])
    s2 = float(resid @ resid) / dof
    cov = s2 * scipy.linalg.cho_solve(cho, np.eye(G.shape[0])[:, :order])[:order]
    a = theta[:order] / scale[:order]
    cov_a = cov[:, :order] / np.outer(scale[:order], scale[:order])
    poles = np.roots(np.concatenate(([1.0], -a))).astype(np.complex128)
    return poles, cov_a, a


def pole_sigma(z: complex, a: FloatArray, cov_a: FloatArray, fs_d: float) -> tuple[float, float]:
    """One-sigma frequency (Hz) and damping of the pole ``z`` of ``z^n - sum a_j z^(n-j)``.

    First-order propagation: ``dz / da_j = z^(n-j) / A'(z)`` (implicit differentiation of
    ``A(z) = 0``), then ``s = fs log z``, ``f = |s| / 2 pi``, ``zeta = -Re s / |s|``.
    """
    n = a.size
    dA = n * z ** (n - 1) - sum((n - j) * a[j - 1] * z ** (n - j - 1) for j in range(1, n))
    if dA == 0:
        return math.nan, math.nan
    g = np.array([z ** (n - j) for j in range(1, n + 1)]) / dA  # dz/da_j
    s = np.log(z) * fs_d
    ds = fs_d * g / z
    mag = abs(s)
    # df = Re(conj(s) ds) / (2 pi |s|); dzeta = -Re(ds)/|s| + Re(s) Re(conj(s) ds)/|s|^3
    r_f = (np.conj(s) * ds).real / (2 * np.pi * mag)
    r_z = -ds.real / mag + s.real * (np.conj(s) * ds).real / mag**3
    var_f = float(r_f @ cov_a @ r_f)
    var_z = float(r_z @ cov_a @ r_z)
    return math.sqrt(max(var_f, 0.0)), math.sqrt(max(var_z, 0.0))
