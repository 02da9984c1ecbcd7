"""How well a returned model fits the estimation data: simulation and one-step prediction.

Every figure :func:`observer.n4sid` reports is computed here on the model it returns
(``A`` real block diagonal: 2x2 blocks ``[[a, -b], [b, a]]`` for complex pairs, 1x1 for
real poles), never on an intermediate regression, as a user would measure it (the
model starts at rest in each segment; only each output's offset is removed).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as la
import scipy.signal as sig

from .types import FloatArray


def _modal_blocks(A: FloatArray) -> list[slice]:
    """Return the 1x1 and 2x2 diagonal blocks of a real block-diagonal ``A``."""
    n = A.shape[0]
    out, x = [], 0
    while x < n:
        w = 2 if x + 1 < n and A[x + 1, x] != 0.0 else 1
        out.append(slice(x, x + w))
        x += w
    return out


def _block_pole(A: FloatArray, sl: slice) -> complex:
    if sl.stop - sl.start == 1:
        return complex(A[sl.start, sl.start])
    return complex(A[sl.start, sl.start], A[sl.start + 1, sl.start])


def simulate(
    A: FloatArray, B: FloatArray, C: FloatArray, D: FloatArray, u: FloatArray
) -> FloatArray:
    """Return the forced response ``y = C x + D u`` from ``x[0] = 0``, (p, N).

    One first-order (complex for a pair) filter per modal block.
    """
    y = D @ u
    for sl in _modal_blocks(A):
        lam = _block_pole(A, sl)
        if sl.stop - sl.start == 1:
            v = B[sl.start] @ u
            x = sig.lfilter([0.0, 1.0], [1.0, -lam.real], v)
            y += np.outer(C[:, sl.start], x)
            continue
        v = (B[sl.start] + 1j * B[sl.start + 1]) @ u
        xi = sig.lfilter(np.array([0.0, 1.0 + 0j]), np.array([1.0, -lam]), v)
        y += np.outer(C[:, sl.start], xi.real) + np.outer(C[:, sl.start + 1], xi.imag)
    out: FloatArray = y
    return out


def simulation_residuals(
    A: FloatArray,
    B: FloatArray,
    C: FloatArray,
    D: FloatArray,
    us: list[FloatArray],
    ys: list[FloatArray],
) -> list[FloatArray]:
    """Residual ``y - y_sim`` per segment, (p, N_s) each, from ``x[0] = 0``.

    What a user who simulates the returned model sees; only each segment's offset per
    output (the data's mean, which the model does not carry) is removed.
    """
    out = []
    for u, y in zip(us, ys, strict=True):
        e = y - simulate(A, B, C, D, u)
        out.append(e - e.mean(axis=1, keepdims=True))
    return out


def fit_percent(res: list[FloatArray], ys: list[FloatArray]) -> FloatArray:
    """``100 (1 - |res| / |y - mean y|)`` per output over all segments."""
    err = np.sqrt(sum(np.sum(r**2, axis=1) for r in res))
    ref = np.sqrt(sum(np.sum((y - y.mean(axis=1, keepdims=True)) ** 2, axis=1) for y in ys))
    out: FloatArray = 100.0 * (1.0 - err / np.maximum(ref, 1e-300))
    return out


def prediction_residuals(
    A: FloatArray,
    B: FloatArray,
    C: FloatArray,
    D: FloatArray,
    K: FloatArray,
    us: list[FloatArray],
    ys: list[FloatArray],
) -> list[FloatArray]:
    """One-step prediction errors of the predictor ``x+ = A x + B u + K (y - C x - D u)``.

    From ``x[0] = 0`` in each segment, each output's mean error removed (as for the
    simulation). Evaluated in the eigenbasis ``F = A - K C = V L V^-1``: the predicted
    output is ``Re(C V z)`` with one first-order filter ``z_k`` per eigenvalue driven by
    ``(V^-1 G)_k [u; y]``, and of each conjugate pair only one is filtered (the real
    ``F`` makes the other its conjugate), so the cost is ``n/2`` filters and
    ``(m + p) n / 2 + p n / 2`` multiply-adds per sample; forming the states
    (``V z``, ``n^2`` per sample) and solving with ``V`` for each sample's drive cost
    ten times that on the bench's 30 states. When the basis is ill conditioned
    (condition number above 1e8, where the rounding would show) by the plain recursion.
    """
    F = A - K @ C
    G = np.hstack([B - K @ D, K])
    lam, V = la.eig(F)
    cond = np.linalg.cond(V)
    out = []
    if cond < 1e8:
        # la.eig of a real matrix returns exact conjugate pairs: keep the upper half
        # and the real ones, and count each kept pair member twice
        keep = lam.imag >= 0.0
        weight = np.where(lam.imag[keep] > 0.0, 2.0, 1.0)
        drive_map = la.solve(V, G.astype(np.complex128))[keep]
        CV = (C @ V)[:, keep] * weight[None, :]
        lam_k = lam[keep]
    for u, y in zip(us, ys, strict=True):
        w = np.vstack([u, y])
        if cond < 1e8:
            Z = drive_map @ w
            for k in range(len(lam_k)):
                Z[k] = sig.lfilter(np.array([0.0, 1.0 + 0j]), np.array([1.0, -lam_k[k]]), Z[k])
            yhat = (CV @ Z).real  # one complex product: Z.real and Z.imag were copied
        else:
            x = np.zeros((A.shape[0], w.shape[1]))
            for t in range(w.shape[1] - 1):
                x[:, t + 1] = F @ x[:, t] + G @ w[:, t]
            yhat = C @ x
        e = y - yhat - D @ u
        out.append(e - e.mean(axis=1, keepdims=True))
    return out
