"""Step 1-2 of :func:`observer.n4sid`: the band of interest, decimation, the subspace step.

The band is where an input explains an output (Welch coherence > 0.5). The LQ factor of
the block Hankel matrix ``[Uf; Up; Yp; Yf]`` is the Cholesky factor of its Gram matrix,
accumulated with chunked GEMMs segment by segment (never bridging a boundary, never
forming the ``(2 i (m + p), N)`` matrix). The N4SID, MOESP and CVA weightings act on that
small factor (Van Overschee & De Moor 1996, ch. 4, pp. 95-130; Verhaegen & Verdult 2007,
ch. 9, pp. 292-337); ``A`` and ``C`` follow from the shift invariance of the extended
observability matrix (Verhaegen & Verdult 2007, eq. 9.30, p. 303). Only its poles (and
output shapes) are kept.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as la
import scipy.signal as sig

from ._modal_regression import _Poles, _to_s
from .errors import NumericalError
from .types import ComplexArray, FloatArray


def _band_hz(us: list[FloatArray], ys: list[FloatArray], fs_hz: float) -> tuple[float, float]:
    """Upper edges of the band of interest: coherence, and resonances.

    The first is the highest frequency at which some input explains some output (Welch
    coherence > 0.5), the edge of the refinement's bins. The second, which sets the
    decimation, is 1.5 times the highest coherent resonance peak of the measured
    transfer function (a local maximum of ``|H|`` with a prominence of at least 3),
    when below the first: a low-noise record stays coherent far above its last mode
    (the mass line), and decimating only to that edge left the block horizon a
    fraction of the slow modes' periods (at 50 Hz, 6 of 15 modes instead of 12).
    """
    best = 0.0
    peak = 0.0
    for u, y in zip(us, ys, strict=True):
        n = u.shape[1]
        # fine resolution (lightly damped modes are narrow peaks), at least 7 averages;
        # in samples and not in seconds so that it does not depend on the time unit
        # (4096 samples: 0.012 Hz at the IP bench's 50 Hz)
        nper = min(n // 4, 4096)
        if nper < 32:
            continue
        f, Pyy = sig.welch(y, fs=fs_hz, nperseg=nper)
        _, Puu = sig.welch(u, fs=fs_hz, nperseg=nper)
        for j in range(u.shape[0]):
            if not np.any(Puu[j] > 0):
                continue
            _, Puy = sig.csd(u[j][None, :], y, fs=fs_hz, nperseg=nper)
            with np.errstate(divide="ignore", invalid="ignore"):
                coh = np.abs(Puy) ** 2 / (Puu[j][None, :] * Pyy)
                logH = np.log(np.abs(Puy) / Puu[j][None, :])
            coh = np.nan_to_num(coh)
            hit = np.nonzero(np.max(coh, axis=0) > 0.5)[0]
            if hit.size:
                best = max(best, float(f[hit[-1]]))
            for k in range(logH.shape[0]):
                fin = np.isfinite(logH[k])
                if not np.any(fin):
                    continue
                row = np.where(fin, logH[k], np.min(logH[k][fin]))
                pk, _ = sig.find_peaks(row, prominence=math.log(3.0))
                # coherence near the peak: a resonance narrower than a bin biases the
                # estimate down at the peak itself (leakage)
                near = (
                    np.array([coh[k, max(0, i - 3) : i + 4].max() for i in pk], dtype=np.float64)
                    if pk.size
                    else np.zeros(0)
                )
                pk = pk[(near > 0.6) & (f[pk] > 0)]
                if pk.size:
                    peak = max(peak, float(f[pk[-1]]))
    if best <= 0:
        return fs_hz / 2.0, fs_hz / 2.0
    return best, min(best, 1.5 * peak) if peak > 0 else best


def _decimate(x: FloatArray, q: int) -> FloatArray:
    if q == 1:
        return x
    out: FloatArray = sig.resample_poly(x, 1, q, axis=1)
    return out


def _gram(us: list[FloatArray], ys: list[FloatArray], i: int) -> tuple[FloatArray, int]:
    """Gram matrix of [Uf; Up; Yp; Yf] summed over segments, and its column count."""
    m, p = us[0].shape[0], ys[0].shape[0]
    c = m + p
    rows = 2 * i * c
    G = np.zeros((rows, rows))
    cols = 0
    for u, y in zip(us, ys, strict=True):
        w = np.vstack([u, y])
        j = w.shape[1] - 2 * i + 1
        if j <= 0:
            continue
        step = max(256, int(2**22 // rows))
        for s in range(0, j, step):
            e = min(j, s + step)
            H = np.empty((rows, e - s))
            for k in range(2 * i):
                H[k * c : (k + 1) * c] = w[:, s + k : e + k]
            G += H @ H.T
        cols += j
    # rows of H are time blocks [u_k; y_k]; reorder to Uf, Up, Yp, Yf
    blk = np.arange(2 * i)[:, None] * c
    uidx = (blk + np.arange(m)[None, :]).ravel()
    yidx = (blk + m + np.arange(p)[None, :]).ravel()
    order = np.concatenate([uidx[i * m :], uidx[: i * m], yidx[: i * p], yidx[i * p :]])
    return G[np.ix_(order, order)] / max(cols, 1), cols


def _chol(G: FloatArray) -> FloatArray:
    d = np.sqrt(np.maximum(np.diag(G), 1e-300))
    Gs = G / d[:, None] / d[None, :]
    eps = 1e-12
    for _ in range(8):
        try:
            L = la.cholesky(Gs + eps * np.eye(len(Gs)), lower=True)
        except la.LinAlgError:
            eps *= 100.0
            continue
        out: FloatArray = d[:, None] * L
        return out
    raise NumericalError("the data Gram matrix is not positive definite even when regularised")


def _subspace(
    us: list[FloatArray], ys: list[FloatArray], i: int, weighting: str
) -> tuple[FloatArray, FloatArray]:
    """Weighted left singular vectors and singular values of the projection."""
    m, p = us[0].shape[0], ys[0].shape[0]
    G, _ = _gram(us, ys, i)
    L = _chol(G)
    a, b = m * i, m * i + (m + p) * i
    L32 = L[b:, a:b]
    if weighting == "MOESP":
        M = L32
        W1i = None
    elif weighting == "CVA":
        L33 = L[b:, b:]
        Ls = _chol(L32 @ L32.T + L33 @ L33.T)
        M = la.solve_triangular(Ls, L32, lower=True)
        W1i = Ls
    else:  # N4SID: the oblique projection Yf /_Uf Wp, right weighting identity
        L21, L22 = L[a:b, :a], L[a:b, a:b]
        M = L32 @ la.solve_triangular(L22, np.hstack([L21, L22]), lower=True)
        W1i = None
    U, s, _ = la.svd(M, full_matrices=False)
    if W1i is not None:
        U = W1i @ U
    return U, s


def _poles_from_gamma(
    U: FloatArray, s: FloatArray, n: int, p: int
) -> tuple[ComplexArray, ComplexArray]:
    """Discrete poles and complex output shapes of the order-n shift-invariant model."""
    Gam = U[:, :n] * np.sqrt(s[:n])
    C = Gam[:p]
    A = la.lstsq(Gam[:-p], Gam[p:])[0]
    lam, V = la.eig(A)
    return lam.astype(np.complex128), (C @ V).astype(np.complex128)


def _select_poles(
    lam: ComplexArray, shapes: ComplexArray, dt: float, enforce_stability: bool
) -> tuple[_Poles, ComplexArray]:
    """One pole per conjugate pair plus the real poles, stabilised if asked."""
    lam = lam.copy()
    if enforce_stability:
        out = np.abs(lam) >= 1.0
        lam[out] = 1.0 / np.conj(lam[out]) * (1 - 1e-6)
    real = np.abs(lam.imag) <= 1e-9 * np.maximum(np.abs(lam), 1e-300)
    keep = real | (lam.imag > 0)
    lam, shapes, real = lam[keep], shapes[:, keep], real[keep]
    # a negative real discrete pole has no continuous-time twin: keep its decay only
    lam = np.where(np.abs(lam) < 1e-8, 1e-8 + 0j, lam).astype(np.complex128)
    s = np.where(real, np.log(np.abs(lam)) + 0j, _to_s(lam, 1.0)) / dt
    return _Poles(s=s.astype(np.complex128), real=real.astype(bool)), shapes
