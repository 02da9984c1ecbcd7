"""Combined deterministic-stochastic subspace identification (N4SID family).

The pipeline, for long records of lightly damped structures sampled far above their
modes (the Virgo inverted pendulum: 0.035-2.4 Hz at 50 Hz):

1. **Band and rate.** Each channel is scaled to unit variance. The band of interest is
   the highest frequency at which an input explains an output (Welch coherence > 0.5);
   the subspace step runs on centred data low-passed and decimated by ``q``
   (polyphase FIR) so that the block horizon covers the slow modes (at 50 Hz a
   40-sample horizon is 0.8 s, a tenth of the IP period, and the poles crowd at z = 1).
2. **Subspace step** (Van Overschee & De Moor 1996, ch. 4, pp. 95-130; Verhaegen &
   Verdult 2007, ch. 9, pp. 292-337). The LQ factor of the block Hankel matrix
   ``[Uf; Up; Yp; Yf]`` is the Cholesky factor of its Gram matrix, accumulated with
   chunked GEMMs segment by segment (never bridging a boundary, never forming the
   ``(2 i (m + p), N)`` matrix). The N4SID, MOESP and CVA weightings act on that small
   factor; ``A`` and ``C`` follow from the shift invariance of the extended observability
   matrix (Verhaegen & Verdult 2007, eq. 9.30, p. 303). Only its poles (and output
   shapes) are kept.
3. **Refinement.** Output-error refinement of the continuous poles at the native rate in
   the frequency domain (DFT bins of the band; the per-segment transient terms make the
   fit exact for finite records, Pintelon & Schoukens 2012, sec. 6.3), by variable
   projection (Golub & Pereyra 2003, *Inverse Problems* 19, R1-R26, Kaufman's
   Jacobian): for fixed poles the per-mode residues, the feed-through and the
   transients enter linearly and are projected out, and Levenberg-Marquardt moves the
   poles. A first pass weights each output by its residual RMS, the second weights
   each bin by the inverse of the smoothed residual (coloured disturbances, approximate
   ML). Peaks of input-residual coherence mark missed modes; they replace the pairs (or
   two real poles) whose removal costs least, kept when Akaike's criterion agrees.
4. **Native rate.** Continuous poles ``s`` map exactly to ``z = exp(s dt)`` at the data's
   own rate, where the residues, ``D``, each segment's offset and initial state are
   re-estimated by linear least squares in the time domain (each mode simulated with
   ``scipy.signal.lfilter``); each mode's residue matrix is reduced to rank one.
5. **Stochastic part.** With ``A`` and ``C`` fixed, the output-error residual's Welch
   spectra are fitted (non-negative least squares, Whittle-like reweighting) by white
   process noise per modal block plus white noise per output; the Kalman DARE then
   gives ``K`` and the innovation covariance (Verhaegen & Verdult 2007, sec. 5.7). The
   covariance-sequence route through the positive-real Riccati equation (Van Overschee
   & De Moor 1996, sec. 3.1.4, pp. 62-64) was tried and breaks here: with poles at
   ``|z| = 0.9999`` tiny errors in ``G`` make the spectrum negative at the resonances.
"""

from __future__ import annotations

import functools
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
import scipy.linalg as la
import scipy.optimize as opt
import scipy.signal as sig
from numpy.typing import ArrayLike, NDArray

from ._blas import one_blas_thread
from .errors import DimensionError, IdentificationError, NumericalError
from .types import FloatArray, StateSpaceModel

__all__ = ["IdentificationResult", "n4sid"]

Weighting = Literal["N4SID", "MOESP", "CVA"]
_WEIGHTINGS = ("N4SID", "MOESP", "CVA")
ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True)
class IdentificationResult:
    """The outcome of :func:`n4sid`.

    Attributes
    ----------
    model : StateSpaceModel
        Innovation-form model at the data's own rate ``dt_s``, with ``K`` and
        ``noise_covariance`` (the innovation covariance), in real block-diagonal modal
        coordinates (2x2 blocks for complex pairs, 1x1 for real poles).
    singular_values : (i p,) array
        Singular values of the weighted projection the poles come from.
    order : int
        Model order ``n``.
    order_reason : str
        Why this order: given by the caller, or the criterion and its numbers.
    horizon : int
        Block rows ``i`` of the subspace step, in samples at the internal rate.
    weighting : str
        ``"N4SID"``, ``"MOESP"`` or ``"CVA"``.
    decimation : int
        Internal decimation factor ``q`` of the subspace and refinement steps (1 = none).
    band_hz : float
        Upper edge of the band of interest found in the data.
    fit_percent : (p,) array
        Simulation fit ``100 (1 - |y - y_sim| / |y - mean y|)`` per output on the
        estimation data (deterministic part only, initial states estimated).
    refinement_iterations : int
        Levenberg-Marquardt steps taken in the refinement (0 when disabled).
    timings_s : dict
        Wall-clock seconds per stage.
    canonical_correlations : (k,) array or None
        When the order was chosen from the data: the canonical correlations between
        future outputs (future inputs projected out) and the past that it was chosen
        from, largest first.
    order_criterion : (k,) array or None
        Bauer's criterion ``SVC(n)`` for ``n = 0, 1, ...``; the order is its minimiser.
    """

    model: StateSpaceModel
    singular_values: FloatArray
    order: int
    order_reason: str
    horizon: int
    weighting: str
    decimation: int
    band_hz: float
    fit_percent: FloatArray
    refinement_iterations: int
    timings_s: dict[str, float] = field(default_factory=dict)
    canonical_correlations: FloatArray | None = None
    order_criterion: FloatArray | None = None


# --------------------------------------------------------------------------- validation


def _as_segments(name: str, value: Any) -> list[FloatArray]:
    if isinstance(value, np.ndarray) or not isinstance(value, Sequence):
        raw: list[Any] = [value]
    elif len(value) > 0 and all(np.ndim(v) == 0 for v in value):
        raw = [value]  # one plain list of numbers: one channel
    elif len(value) > 0 and all(np.ndim(v) == 1 for v in value):
        raw = [value]  # a list of channels: one segment
    else:
        raw = list(value)
    if not raw:
        raise IdentificationError(f"{name} holds no segment")
    out = []
    for s, seg in enumerate(raw):
        try:
            arr = np.array(seg, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise DimensionError(f"{name} segment {s} is not numeric: {exc}") from None
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2:
            raise DimensionError(
                f"{name} segment {s} has shape {arr.shape}, expected (n_channels, n_samples)"
            )
        bad = ~np.isfinite(arr)
        if bad.any():
            ch, k = np.argwhere(bad)[0]
            raise IdentificationError(
                f"{name} segment {s} has a non-finite sample in channel {ch} "
                f"at sample {k}: {arr[ch, k]}"
            )
        out.append(arr)
    return out


def _validate(u: Any, y: Any) -> tuple[list[FloatArray], list[FloatArray]]:
    us = _as_segments("u", u)
    ys = _as_segments("y", y)
    if len(us) != len(ys):
        raise IdentificationError(f"u has {len(us)} segments but y has {len(ys)}")
    m, p = us[0].shape[0], ys[0].shape[0]
    for s, (a, b) in enumerate(zip(us, ys, strict=True)):
        if a.shape[0] != m:
            raise DimensionError(f"u segment {s} has {a.shape[0]} channels, expected {m}")
        if b.shape[0] != p:
            raise DimensionError(f"y segment {s} has {b.shape[0]} channels, expected {p}")
        if a.shape[1] != b.shape[1]:
            raise IdentificationError(
                f"segment {s}: u has {a.shape[1]} samples but y has {b.shape[1]}"
            )
    if m < 1:
        raise DimensionError("u has no input channel; n4sid needs at least one input")
    if p < 1:
        raise DimensionError("y has no output channel")
    return us, ys


# --------------------------------------------------------------------------- band and rate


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
        # resolution near 0.01 Hz: lightly damped modes are narrow peaks
        nper = int(min(n // 4, 2 ** max(8, math.ceil(math.log2(max(fs_hz * 80.0, 2.0))))))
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


# --------------------------------------------------------------------------- subspace step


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


def _choose_order(
    ud: list[FloatArray], yd: list[FloatArray], n_cap: int
) -> tuple[int, str, FloatArray, FloatArray, int]:
    """Order from Bauer's singular value criterion on the CVA canonical correlations.

    ``SVC(n) = sigma_(n+1)^2 + d(n) log(T) / T`` with ``d(n) = 2 n (m + p)`` and ``T``
    the number of block columns; the order is its minimiser below ``n_cap``
    (D. Bauer, "Order estimation for subspace methods", *Automatica* 37 (2001),
    1561-1573, eq. 9 and Theorem 4, p. 1566: consistent for ``C(T) = log T``). The
    canonical correlations are those of the future outputs (the future inputs projected
    out) with the past, on a horizon of 40 block rows (the slow modes need the span).
    Returns the order, the reason, the correlations, the criterion and the horizon.
    """
    m, p = ud[0].shape[0], yd[0].shape[0]
    n_dec = max(a.shape[1] for a in ud)
    i = int(min(40, max(2, (n_dec + 1) // (4 * (m + p) + 2))))
    _, cc = _subspace(ud, yd, i, "CVA")
    cc = np.clip(cc, 0.0, 1.0)
    T = sum(max(0, a.shape[1] - 2 * i + 1) for a in ud)
    n_top = int(min(n_cap, i * p - 1, cc.size - 1))
    nn = np.arange(n_top + 1)
    crit = cc[nn] ** 2 + 2.0 * nn * (m + p) * math.log(T) / T
    n = max(1, int(np.argmin(crit)))
    price = 2.0 * (m + p) * math.log(T) / T
    reason = (
        f"Bauer's singular value criterion (Automatica 37, 2001) on the canonical "
        f"correlations of {i} block rows, T = {T}: minimum at order {n} of {n_top} "
        f"(correlations {n} and {n + 1}: {cc[n - 1]:.3g}, {cc[n]:.3g}); a state is kept "
        f"when it lowers the next squared correlation by more than {price:.2g}"
    )
    return n, reason, cc.astype(np.float64), crit.astype(np.float64), i


# --------------------------------------------------------------------------- modal regression


@dataclass(frozen=True)
class _Poles:
    """Continuous poles: ``s`` (upper half plane for pairs, real for real poles)."""

    s: ComplexArray
    real: NDArray[np.bool_]

    @property
    def n_states(self) -> int:
        return int(np.sum(np.where(self.real, 1, 2)))


def _mode_cols(u: FloatArray, lam: complex, real: bool) -> FloatArray:
    """Responses of one mode to each input, in a partial-fraction basis.

    A real pole gives ``u / (z - lam)``, (N, m). A pair gives ``2 Re p`` and ``-2 Im p``
    per input with ``p = u / (z - lam)`` (complex), (N, 2m): well conditioned even for
    slow modes at a high rate, where the taps ``z^-1 / D`` and ``z^-2 / D`` coincide.
    """
    m, N = u.shape
    if real:
        f = sig.lfilter([1.0], [1.0, -lam.real], u, axis=1)
        out = np.zeros((N, m))
        out[1:] = f[:, :-1].T
        return out
    fc = sig.lfilter(np.array([1.0 + 0j]), np.array([1.0, -lam]), u, axis=1)
    out = np.zeros((N, 2 * m))
    out[1:, 0::2] = 2.0 * fc[:, :-1].real.T
    out[1:, 1::2] = -2.0 * fc[:, :-1].imag.T
    return out


def _init_cols(N: int, lam: complex, real: bool) -> FloatArray:
    if real:
        col: FloatArray = (lam.real ** np.arange(N, dtype=np.float64))[:, None]
        return col
    pw = np.exp(np.log(complex(lam)) * np.arange(N))
    return np.column_stack([2.0 * pw.real, -2.0 * pw.imag])


@dataclass
class _Layout:
    in_slices: list[slice]
    init_slices: list[list[slice]]  # [segment][mode]
    d_slice: slice
    n_cols: int
    offsets: list[int]  # one constant column per segment (time domain only)


def _layout(poles: _Poles, m: int, nseg: int) -> _Layout:
    c = 0
    ins = []
    for r in poles.real:
        w = m if r else 2 * m
        ins.append(slice(c, c + w))
        c += w
    d = slice(c, c + m)
    c += m
    inits = []
    for _ in range(nseg):
        row = []
        for r in poles.real:
            w = 1 if r else 2
            row.append(slice(c, c + w))
            c += w
        inits.append(row)
    return _Layout(ins, inits, d, c + nseg, list(range(c, c + nseg)))


def _active_cols(
    lay: _Layout, seg: int, inputs: NDArray[np.bool_], offset: bool = False
) -> NDArray[np.intp]:
    """Columns that can be non-zero in one segment: its live inputs and its transients.

    Three one-input experiments merged into one 3-input model make the regression
    block sparse; skipping the zero blocks divides time and memory by the segment count.
    """
    m = len(inputs)
    idx: list[int] = []
    for sl in lay.in_slices:
        w = (sl.stop - sl.start) // m
        for j in np.nonzero(inputs)[0]:
            idx.extend(range(sl.start + w * int(j), sl.start + w * (int(j) + 1)))
    idx.extend(lay.d_slice.start + int(j) for j in np.nonzero(inputs)[0])
    for sl in lay.init_slices[seg]:
        idx.extend(range(sl.start, sl.stop))
    if offset:
        idx.append(lay.offsets[seg])
    return np.asarray(idx, dtype=np.intp)


def _tphi(u: FloatArray, lam: ComplexArray, poles: _Poles, lay: _Layout, seg: int) -> FloatArray:
    """Time-domain regressors of one segment, full column layout."""
    N = u.shape[1]
    Phi = np.zeros((N, lay.n_cols))
    for k, (lk, rk) in enumerate(zip(lam, poles.real, strict=True)):
        Phi[:, lay.in_slices[k]] = _mode_cols(u, complex(lk), bool(rk))
        Phi[:, lay.init_slices[seg][k]] = _init_cols(N, complex(lk), bool(rk))
    Phi[:, lay.d_slice] = u.T
    Phi[:, lay.offsets[seg]] = 1.0
    return Phi


@dataclass(frozen=True)
class _Block:
    """One segment's rows of a regression: active columns ``idx`` only."""

    Phi: FloatArray
    idx: NDArray[np.intp]
    Y: FloatArray
    W: FloatArray | None


@dataclass(frozen=True)
class _Fit:
    """Per-output weighted least squares over segment blocks, kept for projections.

    Solved by scaled normal equations with a tiny ridge; ``res`` holds the weighted
    residual of each block, (rows, p).
    """

    blocks: tuple[_Block, ...]
    chos: tuple[tuple[FloatArray, bool], ...]
    scales: tuple[FloatArray, ...]
    beta: FloatArray
    res: tuple[FloatArray, ...]
    wphis: tuple[tuple[FloatArray, ...], ...]  # [output][block] weighted regressors
    out_scale: FloatArray | None = None  # outputs scaled before a shared solve: beta / b

    def perp(self, G: list[FloatArray]) -> list[FloatArray]:
        """Remove from each block's ``G`` its projection on the weighted regressors, in place.

        ``G`` has ``p k`` columns, already weighted: columns ``l k .. (l + 1) k - 1``
        belong to output ``l`` (contiguous blocks, so every product is a plain GEMM: a
        stride-``p`` column slice was copied by numpy before each of them).
        """
        p = self.beta.shape[1]
        n = self.beta.shape[0]
        k = G[0].shape[1] // p
        for j in range(p):
            cols = slice(j * k, (j + 1) * k)
            t = np.zeros((n, k))
            wp = self.wphis[0] if len(self.wphis) == 1 else self.wphis[j]
            for b, w, g in zip(self.blocks, wp, G, strict=True):
                t[b.idx] += w.T @ g[:, cols]
            ch = self.chos[0] if len(self.chos) == 1 else self.chos[j]
            sc = self.scales[0] if len(self.scales) == 1 else self.scales[j]
            z = la.cho_solve(ch, t / sc[:, None]) / sc[:, None]
            for b, w, o in zip(self.blocks, wp, G, strict=True):
                o[:, cols] -= w @ z[b.idx]
        return G


def _project(blocks: list[_Block], n_cols: int, refine_steps: int = 0) -> _Fit:
    """Least squares of every output on the blocks' regressors (shared when unweighted)."""
    p = blocks[0].Y.shape[1]
    weighted = blocks[0].W is not None
    chos, scales, wphis = [], [], []
    beta = np.zeros((n_cols, p))
    res: list[FloatArray] = [np.empty_like(b.Y) for b in blocks]
    for j in range(p if weighted else 1):
        M = np.zeros((n_cols, n_cols))
        rhs = np.zeros((n_cols, p if not weighted else 1))
        wps = []
        for b in blocks:
            wp = b.Phi if b.W is None else b.Phi * b.W[:, j : j + 1]
            wy = b.Y if b.W is None else (b.Y[:, j] * b.W[:, j])[:, None]
            M[np.ix_(b.idx, b.idx)] += wp.T @ wp
            rhs[b.idx] += wp.T @ wy
            wps.append((wp, wy))
        d = np.sqrt(np.diag(M))
        d[d == 0] = 1.0
        Ms = M / d[:, None] / d[None, :]
        ridge = 1e-11
        for _ in range(8):
            try:
                cho = la.cho_factor(Ms + ridge * np.eye(n_cols))
                break
            except la.LinAlgError:
                ridge *= 100.0
        else:  # pragma: no cover - a ridge of unit size always factors
            raise NumericalError("the regression normal equations cannot be factored")
        coef = la.cho_solve(cho, rhs / d[:, None]) / d[:, None]
        for step in range(refine_steps + 1):
            # semi-normal equations plus refinement steps recover QR accuracy
            corr = np.zeros_like(coef)
            for r, b, (wp, wy) in zip(res, blocks, wps, strict=True):
                rr = wy - wp @ coef[b.idx]
                if weighted:
                    r[:, j] = rr[:, 0]
                else:
                    r[:] = rr
                if step < refine_steps:
                    corr[b.idx] += wp.T @ rr
            if step < refine_steps:
                coef = coef + la.cho_solve(cho, corr / d[:, None]) / d[:, None]
        if weighted:
            beta[:, j] = coef[:, 0]
        else:
            beta[:] = coef
        chos.append(cho)
        scales.append(d)
        wphis.append(tuple(wp for wp, _ in wps))
    return _Fit(tuple(blocks), tuple(chos), tuple(scales), beta, tuple(res), tuple(wphis))


def _to_s(lam: ComplexArray, dt: float) -> ComplexArray:
    out: ComplexArray = (np.log(lam.astype(np.complex128)) / dt).astype(np.complex128)
    return out


def _lam(s: ComplexArray, dt: float) -> ComplexArray:
    out: ComplexArray = np.exp(s * dt)
    return out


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


def _s_of(theta: FloatArray) -> ComplexArray:
    """Pair poles from (log natural frequency, damping ratio)."""
    wn = np.exp(theta[:, 0])
    z = theta[:, 1]
    out: ComplexArray = wn * (-z + 1j * np.sqrt(1.0 - z**2))
    return out


@dataclass(frozen=True)
class _Spectra:
    """DFT bins of one segment in the band: ``z^-1`` at each bin, U (m, L), Y (L, p)."""

    zinv: ComplexArray
    U: ComplexArray
    Y: ComplexArray
    duration_s: float


def _spectra(
    us: list[FloatArray], ys: list[FloatArray], dt: float, f_hi_hz: float
) -> list[_Spectra]:
    out = []
    for u, y in zip(us, ys, strict=True):
        N = u.shape[1]
        f = np.fft.rfftfreq(N, dt)
        sel = (f > 0) & (f <= f_hi_hz)
        norm = 1.0 / math.sqrt(N)
        Uf = np.fft.rfft(u, axis=1)[:, sel] * norm
        Yf = np.fft.rfft(y, axis=1)[:, sel].T * norm
        out.append(_Spectra(np.exp(-2j * np.pi * f[sel] * dt), Uf, Yf, N * dt))
    return out


def _fphi(x: _Spectra, lam: ComplexArray, poles: _Poles, lay: _Layout, seg: int) -> ComplexArray:
    """Frequency-domain regressors of one segment: ``Y = Phi beta`` exactly.

    The DFT of a finite record of ``y = G(z) u`` is ``G U + T`` with ``T`` rational
    with the same poles (Pintelon & Schoukens 2012, *System Identification: A
    Frequency Domain Approach*, 2nd ed., sec. 6.3, pp. 176-180): the per-segment
    ``init`` columns carry ``T``. Same partial-fraction basis as :func:`_mode_cols`.
    """
    zi = x.zinv
    Phi = np.zeros((len(zi), lay.n_cols), dtype=np.complex128)
    for k, (lk, rk) in enumerate(zip(lam, poles.real, strict=True)):
        if rk:
            base = 1.0 / (1.0 - lk.real * zi)
            Phi[:, lay.in_slices[k]] = (x.U * (zi * base)).T
            Phi[:, lay.init_slices[seg][k]] = base[:, None]
            continue
        bl = 1.0 / (1.0 - lk * zi)
        blc = 1.0 / (1.0 - np.conj(lk) * zi)
        P = (x.U * (zi * bl)).T
        Pc = (x.U * (zi * blc)).T
        blk = np.empty((len(zi), 2 * x.U.shape[0]), dtype=np.complex128)
        blk[:, 0::2] = P + Pc
        blk[:, 1::2] = 1j * (P - Pc)
        Phi[:, lay.in_slices[k]] = blk
        Phi[:, lay.init_slices[seg][k]] = np.column_stack([bl + blc, 1j * (bl - blc)])
    Phi[:, lay.d_slice] = x.U.T
    return Phi


def _ri(X: ComplexArray) -> FloatArray:
    out: FloatArray = np.vstack([X.real, X.imag])
    return out


def _live_inputs(U: NDArray[Any]) -> NDArray[np.bool_]:
    e = np.sum(np.abs(U) ** 2, axis=1)
    out: NDArray[np.bool_] = e > 1e-20 * max(float(np.max(e)), 1e-300)
    return out


def _fproject(
    sp: list[_Spectra], lam: ComplexArray, poles: _Poles, lay: _Layout, W: list[FloatArray]
) -> tuple[list[ComplexArray], _Fit]:
    Phis, blocks = [], []
    # one weight per output (the first pass) leaves one projector for every output
    flat = all(bool(np.all(w == w[:1])) for w in W)
    for g, x in enumerate(sp):
        idx = _active_cols(lay, g, _live_inputs(x.U))
        Phi = _fphi(x, lam, poles, lay, g)[:, idx]
        Phis.append(Phi)
        if flat:
            blocks.append(_Block(_ri(Phi), idx, _ri(x.Y) * W[g][:1], None))
        else:
            blocks.append(_Block(_ri(Phi), idx, _ri(x.Y), W[g]))
    fit = _project(blocks, lay.n_cols)
    if flat:
        # the shared solve fitted b_l y_l: report the coefficients of y itself
        b = W[0][0].copy()
        fit = replace(fit, beta=fit.beta / b[None, :], out_scale=b)
    return Phis, fit


def _weights(
    sp: list[_Spectra], poles: _Poles, dt: float, smooth_hz: float, flat: bool = False
) -> list[FloatArray]:
    """Weights per bin and output: the inverse of the first fit's smoothed residual.

    The unmeasured disturbances are coloured (ground motion drives the same modes), so
    weighting each bin by the inverse noise amplitude approximates the maximum-
    likelihood frequency-domain estimator (Pintelon & Schoukens 2012, sec. 9.6,
    pp. 283-290). Rows follow :func:`_ri` (real parts, then imaginary parts). With
    ``flat``, one weight per output (its residual RMS): the first pass, before the
    poles are good enough for the residual to be noise.
    """
    lay = _layout(poles, sp[0].U.shape[0], len(sp))
    scale = np.sqrt(np.mean(np.vstack([np.abs(x.Y) ** 2 for x in sp]), axis=0))
    W0 = [np.ones((2 * len(x.zinv), x.Y.shape[1])) / np.maximum(scale, 1e-300) for x in sp]
    _, fit = _fproject(sp, _lam(poles.s, dt), poles, lay, W0)
    if flat:
        rms = np.sqrt(
            np.mean(np.vstack([r / w for r, w in zip(fit.res, W0, strict=True)]) ** 2, axis=0)
        )
        rms = np.maximum(rms, 1e-12 * max(float(np.max(rms)), 1e-300))
        return [np.ones_like(w) / rms for w in W0]
    out = []
    for x, r, w0 in zip(sp, fit.res, W0, strict=True):
        res = r / w0
        n = len(x.zinv)
        pw = res[:n] ** 2 + res[n:] ** 2
        df = abs(float(np.angle(x.zinv[1] / x.zinv[0]))) / (2 * np.pi * dt) if n > 1 else 1.0
        width = int(max(5, min(max(n // 4, 1), round(smooth_hz / max(df, 1e-300)))))
        ker = np.ones(width) / width
        edge = np.convolve(np.ones(n), ker, mode="same")
        sm = np.column_stack(
            [np.convolve(pw[:, j], ker, mode="same") / edge for j in range(pw.shape[1])]
        )
        floor = 1e-6 * np.maximum(np.max(sm, axis=0), 1e-300)
        w = 1.0 / np.sqrt(np.maximum(sm, floor))
        out.append(np.vstack([w, w]))
    return out


def _mode_parts(
    x: _Spectra, lam: complex, k: int, lay: _Layout, beta: FloatArray, seg: int
) -> tuple[ComplexArray, ComplexArray]:
    """Split mode k's share of one segment's fit into its lam and conj(lam) fractions."""
    zi = x.zinv
    bl = 1.0 / (1.0 - lam * zi)
    blc = 1.0 / (1.0 - np.conj(lam) * zi)
    bi = beta[lay.in_slices[k]]
    R = bi[0::2] + 1j * bi[1::2]  # (m, p) residues of u / (z - lam)
    t = beta[lay.init_slices[seg][k]]
    tc = t[0] + 1j * t[1]  # (p,)
    pl = (x.U.T * (zi * bl)[:, None]) @ R + bl[:, None] * tc[None, :]
    plc = (x.U.T * (zi * blc)[:, None]) @ R.conj() + blc[:, None] * tc.conj()[None, :]
    return pl, plc


def _refine(
    sp: list[_Spectra],
    poles: _Poles,
    dt: float,
    max_iter: int,
    s_max: float,
    W: list[FloatArray],
) -> tuple[_Poles, int, float]:
    """Levenberg-Marquardt on the pair poles, residues projected out (VarPro).

    Output-error fit in the frequency domain over the band's DFT bins (the transient
    terms make it exact for finite records), with Kaufman's Jacobian
    ``-P_perp (dPhi / dtheta) beta`` (Golub & Pereyra 2003, sec. 3). The parameters of
    a pair are its log natural frequency and damping ratio, so that steps are
    relative, and a mode the input does not excite (zero gradient) stays put.
    """
    m = sp[0].U.shape[0]
    p = sp[0].Y.shape[1]
    lay = _layout(poles, m, len(sp))
    pairs = np.nonzero(~poles.real)[0]
    s = poles.s.copy()
    spp = s[pairs]
    # a pair at s = 0 (z = 1 from the subspace step) has no frequency: start it at the
    # record's lowest bin
    wn0 = np.maximum(np.abs(spp), float(np.min(np.abs(np.angle(sp[0].zinv[:1])))) / dt)
    z0 = np.clip(-spp.real / np.maximum(np.abs(spp), 1e-300), 1e-5, 0.95)
    lo = np.array([-np.inf, 1e-5])
    hi = np.array([math.log(s_max), 0.95])
    theta = np.column_stack([np.log(wn0), z0])
    s[pairs] = _s_of(theta)
    _, fit = _fproject(sp, _lam(s, dt), poles, lay, W)
    cost = float(sum(np.sum(r**2) for r in fit.res))
    # pairs the data do not see (below Akaike's price of a mode) are not moved
    rows = sum(r.size for r in fit.res)
    price = 2.0 * (2 + 2 * m * p + 2 * len(sp) * p) * cost / max(rows, 1)
    rise = _group_rise(fit, {int(k): _mode_columns(lay, int(k)) for k in pairs}, lay.n_cols)
    live = np.array([rise[int(k)] > price for k in pairs], dtype=bool)
    pairs, theta = pairs[live], theta[live]
    if pairs.size == 0:
        return _Poles(s=s, real=poles.real), 0, cost
    mu = 1e-4
    it = 0
    npar = 2 * len(pairs)
    for it in range(1, max_iter + 1):  # noqa: B007
        lam = _lam(s, dt)
        Gs = [np.zeros((2 * len(x.zinv), p * npar)) for x in sp]
        for col, k in enumerate(pairs):
            lk = complex(lam[k])
            ds = np.array([s[k], _dz(theta[col])])
            dlam = lk * dt * ds  # d lambda / d theta
            for g, x in enumerate(sp):
                pl, plc = _mode_parts(x, lk, int(k), lay, fit.beta, g)
                E = x.zinv / (1.0 - lk * x.zinv)
                Ec = x.zinv / (1.0 - np.conj(lk) * x.zinv)
                for d in range(2):
                    gd = pl * (E * dlam[d])[:, None] + plc * (Ec * np.conj(dlam[d]))[:, None]
                    # column (output l, parameter c) at l npar + c: one block per output
                    Gs[g][:, 2 * col + d :: npar] = _ri(gd) * W[g]
        # one projection for all columns: many small GEMMs stall on a loaded machine
        Gs = fit.perp(Gs)
        # rows (bin, output) as the residuals ravel: (rows, p, npar) -> (rows p, npar), a view
        J = -np.vstack([G.reshape(-1, npar) for G in Gs])
        rv = np.concatenate([r.ravel() for r in fit.res])
        JTJ = J.T @ J
        JTr = J.T @ rv
        dg = np.diag(JTJ)
        dg = np.maximum(dg, 1e-8 * max(float(np.max(dg)), 1e-300))
        improved = False
        rel = 0.0
        for _ in range(10):
            try:
                step = -np.linalg.solve(JTJ + mu * np.diag(dg), JTr)
            except np.linalg.LinAlgError:
                mu *= 10
                continue
            if not np.all(np.isfinite(step)):
                mu *= 10
                continue
            thn = np.clip(theta + step.reshape(-1, 2), lo, hi)
            sn = s.copy()
            sn[pairs] = _s_of(thn)
            _, fn = _fproject(sp, _lam(sn, dt), poles, lay, W)
            cn = float(sum(np.sum(r**2) for r in fn.res))
            if cn < cost:
                rel = (cost - cn) / cost
                theta, s, fit, cost = thn, sn, fn, cn
                mu = max(mu / 5, 1e-10)
                improved = True
                break
            mu *= 5
        if not improved or rel < 1e-5:
            break
    return _Poles(s=s, real=poles.real), it, cost


def _resolution_floor(poles: _Poles, T: float) -> _Poles:
    """Pairs damped below the record's resolution, held at it.

    A resonance whose half-power bandwidth ``2 zeta f`` is below ``1 / T`` is a
    sinusoid to a record of ``T`` seconds: its damping is not identifiable (a mode
    the excitation does not drive otherwise fits a noise line at a damping of 1e-5,
    a time constant of hours for the observer), so it is set to ``zeta = 1 / (2 f T)``
    at the same natural frequency; the residues are re-estimated afterwards.
    """
    s = poles.s.copy()
    wn = np.abs(s)
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = -s.real / wn
        z_min = np.minimum(math.pi / (wn * T), 0.95)
    low = ~poles.real & (wn > 0) & (zeta < z_min)
    z = z_min[low]
    s[low] = wn[low] * (-z + 1j * np.sqrt(1.0 - z**2))
    return _Poles(s, poles.real)


def _dz(th: FloatArray) -> complex:
    """Return ds/dzeta for s = wn (-zeta + j sqrt(1 - zeta^2))."""
    wn, z = math.exp(th[0]), th[1]
    return complex(-wn, -wn * z / math.sqrt(1.0 - z * z))


def _missing_mode(
    sp: list[_Spectra], poles: _Poles, dt: float, lay: _Layout, W: list[FloatArray]
) -> tuple[list[float], FloatArray, float]:
    """Frequencies where the residual is still coherent with an input: missed modes.

    Returns the peaks of the smoothed residual-input coherence above 0.3, strongest
    first and at least 1 % apart, each mode's weighted contribution to the fit, and
    the cost.
    """
    Phis, fit = _fproject(sp, _lam(poles.s, dt), poles, lay, W)
    contrib = np.zeros(len(lay.in_slices))
    for Phi, b, w in zip(Phis, fit.blocks, W, strict=True):
        pos = {int(c): i for i, c in enumerate(b.idx)}
        for k, sl in enumerate(lay.in_slices):
            cols = [pos[c] for c in range(sl.start, sl.stop) if c in pos]
            if cols:
                part = _ri(Phi[:, cols] @ fit.beta[np.asarray(b.idx[cols])].astype(np.complex128))
                contrib[k] += float(np.sum((part * w) ** 2))
    contrib = np.sqrt(contrib)
    peaks: list[tuple[float, float]] = []
    for x, r in zip(sp, fit.res, strict=True):
        n = len(x.zinv)
        rc = r[:n] + 1j * r[n:]
        width = max(3, n // 400)
        ker = np.ones(width) / width
        f = -np.angle(x.zinv) / (2 * np.pi * dt)
        for j in np.nonzero(_live_inputs(x.U))[0]:
            uj = x.U[j]
            suu = np.convolve(np.abs(uj) ** 2, ker, mode="same")
            for c in range(rc.shape[1]):
                sur = np.convolve(np.conj(uj) * rc[:, c], ker, mode="same")
                srr = np.convolve(np.abs(rc[:, c]) ** 2, ker, mode="same")
                with np.errstate(divide="ignore", invalid="ignore"):
                    coh = np.nan_to_num(np.abs(sur) ** 2 / (suu * srr))
                top, _ = sig.find_peaks(coh, height=0.5, distance=width)
                peaks.extend((float(coh[k]), float(f[k])) for k in top)
    chosen: list[float] = []
    for _, fk in sorted(peaks, reverse=True):
        if all(abs(fk - c) > 0.04 * c for c in chosen):
            chosen.append(fk)
    return chosen, contrib, float(sum(np.sum(r**2) for r in fit.res))


def _mode_columns(lay: _Layout, k: int) -> NDArray[np.intp]:
    """Every column of mode k: its input responses and its transient in each segment."""
    parts = [np.arange(lay.in_slices[k].start, lay.in_slices[k].stop)]
    parts += [np.arange(g[k].start, g[k].stop) for g in lay.init_slices]
    return np.concatenate(parts)


def _group_rise(fit: _Fit, groups: dict[Any, NDArray[np.intp]], n: int) -> dict[Any, float]:
    """Rise of the weighted cost when each column group alone is dropped.

    Dropping a group S of columns from a least-squares fit raises the residual sum of
    squares by ``beta_S^T [(Phi^T Phi)^-1]_SS^-1 beta_S`` (Seber & Lee 2003, *Linear
    Regression Analysis*, sec. 4.2): one factorisation serves every candidate.
    """
    rise = dict.fromkeys(groups, 0.0)
    for j in range(len(fit.chos)):
        ch, d = fit.chos[j], fit.scales[j]
        Minv = la.cho_solve(ch, np.eye(n))
        beta = fit.beta if fit.out_scale is None else fit.beta * fit.out_scale[None, :]
        bs = beta * d[:, None] if len(fit.chos) == 1 else (beta[:, j] * d)[:, None]
        for key, S in groups.items():
            bk = bs[S]
            rise[key] += float(np.sum(bk * np.linalg.solve(Minv[np.ix_(S, S)], bk)))
    return rise


def _least_needed(
    sp: list[_Spectra], poles: _Poles, dt: float, W: list[FloatArray], count: int
) -> list[tuple[int, ...]]:
    """Find the ``count`` state slots whose removal raises the cost least.

    A slot is one pair, or two real poles (the states of one pair). Dropping a group S
    of columns from a least-squares fit raises the residual sum of squares by
    ``beta_S^T [(Phi^T Phi)^-1]_SS^-1 beta_S`` (Seber & Lee 2003, *Linear Regression
    Analysis*, sec. 4.2): one factorisation serves every candidate.
    """
    m = sp[0].U.shape[0]
    lay = _layout(poles, m, len(sp))
    _, fit = _fproject(sp, _lam(poles.s, dt), poles, lay, W)
    n = lay.n_cols

    def cols(ks: tuple[int, ...]) -> NDArray[np.intp]:
        return np.concatenate([_mode_columns(lay, k) for k in ks])

    reals = [int(k) for k in np.nonzero(poles.real)[0]]
    slots: list[tuple[int, ...]] = [(int(k),) for k in np.nonzero(~poles.real)[0]]
    slots += [(k,) for k in reals]  # scored alone, then paired below
    rise = _group_rise(fit, {sl: cols(sl) for sl in slots}, n)
    real_order = sorted(reals, key=lambda k: rise[(k,)])
    cand = {sl: r for sl, r in rise.items() if not poles.real[sl[0]]}
    for a, b in zip(real_order[0::2], real_order[1::2], strict=False):
        cand[(a, b)] = rise[(a,)] + rise[(b,)]
    return sorted(cand, key=lambda sl: cand[sl])[:count]


def _swap(
    poles: _Poles, shapes: ComplexArray, out: list[tuple[int, ...]], f_new_hz: list[float]
) -> tuple[_Poles, ComplexArray, NDArray[np.intp]]:
    """Replace each slot by a lightly damped pair at a new frequency.

    Returns the new poles, shapes (zero for the new pairs) and the new pairs' indices.
    """
    keep = np.ones(len(poles.s), dtype=bool)
    s_new = poles.s.copy()
    real = poles.real.copy()
    added: list[complex] = []
    for sl, fm in zip(out, f_new_hz, strict=True):
        w = 2 * math.pi * fm
        pole = complex(-0.01 * w, w * math.sqrt(1 - 1e-4))
        if len(sl) == 1:
            s_new[sl[0]] = pole
        else:
            keep[list(sl)] = False
            added.append(pole)
    idx_same = [sl[0] for sl in out if len(sl) == 1]
    s_out = np.concatenate([s_new[keep], np.asarray(added, dtype=np.complex128)])
    real_out = np.concatenate([real[keep], np.zeros(len(added), dtype=bool)])
    sh = shapes.copy()
    sh[:, idx_same] = 0.0
    sh = np.hstack([sh[:, keep], np.zeros((shapes.shape[0], len(added)), dtype=np.complex128)])
    new_idx = np.cumsum(keep) - 1
    changed = [int(new_idx[k]) for k in idx_same] + list(
        range(int(keep.sum()), int(keep.sum()) + len(added))
    )
    return _Poles(s_out.astype(np.complex128), real_out), sh, np.asarray(changed, dtype=np.intp)


# --------------------------------------------------------------------------- native rate


def _realise(
    us: list[FloatArray],
    ys: list[FloatArray],
    poles: _Poles,
    shapes: ComplexArray,
    dt: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, list[FloatArray]]:
    """Build A, B, C, D at rate dt in real block form, and each segment's residual.

    Residues, feed-through and initial states by linear least squares in the time
    domain; each mode's residue matrix is reduced to rank one (one state pair per
    mode), modes the inputs do not excite keep the subspace step's output shape.
    """
    m, p = us[0].shape[0], ys[0].shape[0]
    lay = _layout(poles, m, len(us))
    lam = _lam(poles.s, dt)
    blocks = []
    for g, (u, y) in enumerate(zip(us, ys, strict=True)):
        idx = _active_cols(lay, g, _live_inputs(u), offset=True)
        blocks.append(_Block(_tphi(u, lam, poles, lay, g)[:, idx], idx, y.T, None))
    fit = _project(blocks, lay.n_cols, refine_steps=2)
    beta = fit.beta
    n = poles.n_states
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    C = np.zeros((p, n))
    scale_y = math.sqrt(sum(float(np.sum(y**2)) for y in ys)) + 1e-300
    x = 0
    for k, (lk, rk) in enumerate(zip(lam, poles.real, strict=True)):
        sl = lay.in_slices[k]
        bk = beta[sl]  # rows: (input j, tap) pairs, cols: outputs
        contrib = 0.0
        for b in blocks:
            mask = (b.idx >= sl.start) & (b.idx < sl.stop)
            if np.any(mask):
                contrib += float(np.sum((b.Phi[:, mask] @ beta[b.idx[mask]]) ** 2))
        weak = math.sqrt(contrib) < 1e-6 * scale_y
        if rk:
            # y(z) = g / (z - lam) u with g (p, m): rank one, real
            Ur, sv, Vt = np.linalg.svd(bk.T)
            cr, br = Ur[:, 0], sv[0] * Vt[0]
            if weak:
                cr = _unit(shapes[:, k]).real
                br = np.zeros(m)
            A[x, x] = lk.real
            B[x] = br
            C[:, x] = cr
            x += 1
            continue
        R = (bk[0::2] + 1j * bk[1::2]).T  # (p, m) residues of u / (z - lam)
        cvec, bvec = _rank_one(R)
        if weak:
            cvec = _unit(shapes[:, k])
            bvec = np.zeros(m, dtype=np.complex128)
        A[x : x + 2, x : x + 2] = [[lk.real, -lk.imag], [lk.imag, lk.real]]
        B[x] = bvec.real
        B[x + 1] = bvec.imag
        C[:, x] = 2 * cvec.real
        C[:, x + 1] = -2 * cvec.imag
        x += 2
    D = beta[lay.d_slice].T
    return A, B, C, D, [r.T for r in fit.res]


def _blocks(poles: _Poles) -> list[slice]:
    out, x = [], 0
    for r in poles.real:
        w = 1 if r else 2
        out.append(slice(x, x + w))
        x += w
    return out


def _unit(v: ComplexArray) -> ComplexArray:
    nv = float(np.linalg.norm(v))
    out: ComplexArray = v / nv if nv > 0 else np.ones_like(v) / math.sqrt(len(v))
    return out


def _rank_one(R: ComplexArray) -> tuple[ComplexArray, ComplexArray]:
    U, sv, Vh = np.linalg.svd(R)
    return U[:, 0].astype(np.complex128), (sv[0] * Vh[0]).astype(np.complex128)


def _stochastic(
    A: FloatArray, C: FloatArray, res_segs: list[FloatArray], blocks: list[slice]
) -> tuple[FloatArray, FloatArray, str]:
    """K and innovation covariance from the output-error residual's spectrum.

    The residual is modelled as ``C (zI - A)^-1 w + v`` with ``A, C`` fixed, ``w``
    white with one variance per modal block (``q_i I``) and ``v`` white with one
    variance per output. The model spectrum is linear in ``(q, r)``, fitted by
    non-negative least squares to the Welch spectra (relative errors); the Kalman DARE
    with these covariances (Verhaegen & Verdult 2007, sec. 5.7, pp. 162-170) gives the
    predictor gain ``K`` and the innovation covariance ``C P C^T + R``. Non-negative
    covariances keep the equation solvable and ``A - K C`` stable, where the
    covariance-sequence route (positive-real lemma, Van Overschee & De Moor 1996,
    sec. 3.1.4) breaks on lightly damped modes: tiny errors in ``G`` make the spectrum
    negative at the resonances.
    """
    p, n = C.shape
    # enough averages that the relative weighting is not ruled by periodogram scatter
    nper = int(max(16, min(min(r.shape[1] for r in res_segs) // 8, 8192)))
    acc = np.zeros((p, nper // 2 + 1))
    for r in res_segs:
        f, Pr = sig.welch(r, fs=1.0, nperseg=nper, axis=1)
        acc += Pr * r.shape[1]
    Sm = acc / sum(r.shape[1] for r in res_segs) / 2.0  # two-sided, per radian-sample
    keep = (f > 0) & (f < 0.5)
    f, Sm = f[keep], Sm[:, keep]
    z = np.exp(2j * np.pi * f)
    cols = []
    for sl in blocks:
        Ai = A[sl, sl]
        Ci = C[:, sl]
        k = Ai.shape[0]
        # H_i(z) = C_i (zI - A_i)^-1, (n_freq, p, k)
        M = z[:, None, None] * np.eye(k)[None] - Ai[None]
        H = np.einsum("lk,fkj->flj", Ci, np.linalg.inv(M))
        cols.append(np.sum(np.abs(H) ** 2, axis=2).T)  # (p, n_freq) for q_i = 1
    ncol = len(blocks) + p
    rows = Sm.size
    Phi = np.zeros((rows, ncol))
    for i, c in enumerate(cols):
        Phi[:, i] = c.ravel()
    for j in range(p):
        e = np.zeros_like(Sm)
        e[j] = 1.0
        Phi[:, len(blocks) + j] = e.ravel()
    target = Sm.ravel()
    wts = 1.0 / np.maximum(target, 1e-300)
    theta = np.zeros(ncol)
    for _ in range(4):
        # relative errors, then the model's own level as weight (Whittle-like IRLS):
        # a resonance slightly off the data's peak must not veto every mode's power
        sc = np.linalg.norm(Phi * wts[:, None], axis=0)
        sc[sc == 0] = 1.0
        theta, _ = opt.nnls(Phi * wts[:, None] / sc, target * wts, maxiter=50 * ncol)
        theta = theta / sc
        model = Phi @ theta
        wts = 1.0 / np.maximum(model, 1e-3 * np.maximum(target, 1e-300))
    # every mode driven a little: the unexcited ones get a finite Kalman bandwidth
    nb = len(blocks)
    theta[:nb] = np.maximum(theta[:nb], 1e-6 * max(float(np.max(theta[:nb], initial=0.0)), 1e-300))
    var = np.mean(np.hstack(res_segs) ** 2, axis=1)
    Q = np.zeros((n, n))
    for i, sl in enumerate(blocks):
        Q[sl, sl] = theta[i] * np.eye(sl.stop - sl.start)
    # unit-variance channels: the floor keeps R positive definite even for exact data
    var = np.maximum(var, 1e-12)
    driven = int(np.sum(theta[:nb] > 1e-5 * max(float(np.max(theta[:nb], initial=0.0)), 0.0)))
    why = f"spectral noise fit: {driven} driven modes"
    for floor in (1e-6, 1e-4, 1e-2):
        R = np.diag(np.maximum(theta[nb:], floor * var))
        try:
            with warnings.catch_warnings():
                # scipy's balancing step can warn on a cast; the residual check decides
                warnings.simplefilter("ignore", RuntimeWarning)
                P = np.asarray(la.solve_discrete_are(A.T, C.T, Q, R), dtype=np.float64)
        except (la.LinAlgError, ValueError):
            continue
        if not np.all(np.isfinite(P)):
            continue
        Re = C @ P @ C.T + R
        Re = 0.5 * (Re + Re.T)
        K = A @ P @ C.T @ la.inv(Re)
        resid = A @ P @ A.T - P + Q - K @ Re @ K.T
        ok = float(np.max(np.abs(resid))) <= 1e-6 * max(float(np.max(np.abs(P))), 1e-300)
        if ok and np.all(np.isfinite(K)) and np.max(np.abs(la.eigvals(A - K @ C))) < 1.0:
            return K, Re, why
    return np.zeros((n, p)), np.diag(var), "noise model unsolvable: K = 0, output variance"


# --------------------------------------------------------------------------- public


def _one_blas_thread(func: Callable[..., IdentificationResult]) -> Any:
    """Run ``func`` with BLAS limited to one thread, whatever the environment says.

    The identification works on many small and narrow matrices (a few hundred rows),
    where a multi-threaded BLAS spends more time waking and synchronising threads than
    computing: measured on the 2-core machines, the bench plant's 1800 s experiment took
    1.6 s with one OpenBLAS thread and 2.7 s (quiet machine) to 10 s (loaded machine)
    with two. The limit is scoped to the call and shared with concurrent callers
    (:func:`observer._blas.one_blas_thread`).
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> IdentificationResult:
        with one_blas_thread():
            return func(*args, **kwargs)

    return wrapper


@_one_blas_thread
def n4sid(
    u: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    *,
    dt_s: float,
    order: int | None = None,
    horizon: int | None = None,
    weighting: Weighting = "N4SID",
    enforce_stability: bool = True,
    input_names: Sequence[str] | None = None,
    output_names: Sequence[str] | None = None,
    progress: Callable[[float], None] | None = None,
    decimation: int | None = None,
    refine: bool = True,
    max_iterations: int = 8,
    max_inserted_modes: int = 2,
) -> IdentificationResult:
    """Identify an innovation-form state-space model from input-output data.

    Parameters
    ----------
    u : (m, N) array, or list of (m, N_s) arrays
        Inputs, in any unit; a 1-D array is one channel. A list gives segments (separate
        experiments): correlations are accumulated per segment and never bridge a
        boundary, each segment gets its own initial state.
    y : (p, N) array, or list of (p, N_s) arrays
        Outputs, as many segments as ``u``, each as long as its ``u``.
    dt_s : float
        Sample period of the data in seconds.
    order : int, optional
        Model order ``n``. When omitted it is chosen from the data by Bauer's singular
        value criterion on the CVA canonical correlations (consistent, BIC-like
        penalty; ``order_reason`` gives the numbers), at most 60.
    horizon : int, optional
        Block rows ``i`` of the subspace step at the internal rate; by default
        ``max(ceil(4 n / p), 15)`` capped by the data.
    weighting : {"N4SID", "MOESP", "CVA"}
        Weighting of the subspace step (Van Overschee & De Moor 1996, Theorem 12,
        p. 99: ``W1 = I, W2 = I``; ``W1 = I, W2 = Pi_Uf^perp``; CVA ``W1 =
        ((Yf/Uf^perp)(Yf/Uf^perp)^T)^(-1/2)``).
    enforce_stability : bool
        Reflect subspace poles outside the unit circle inside it; refined poles are
        always kept stable.
    input_names, output_names : sequence of str, optional
        Signal names carried by the model.
    progress : callable, optional
        Called with the completed fraction, 0 to 1.
    decimation : int, optional
        Internal decimation factor of the subspace and refinement steps; by default
        chosen so that the internal Nyquist frequency is at least twice the band where
        the inputs are coherent with the outputs.
    refine : bool
        Run the output-error refinement of the poles (step 3 of the module notes).
    max_iterations : int
        Levenberg-Marquardt steps per refinement.
    max_inserted_modes : int
        Rounds of missed-mode insertion (up to three modes a round).

    Returns
    -------
    IdentificationResult
        The model at rate ``dt_s`` with ``K`` and ``noise_covariance``, and how it was
        obtained.

    Raises
    ------
    IdentificationError
        Non-finite samples (naming segment, channel and sample), mismatched lengths or
        segment counts, too few samples for the horizon, an order above what the data
        support, an unknown weighting.
    DimensionError
        Arrays of the wrong shape or a bad ``dt_s``.

    References
    ----------
    P. Van Overschee and B. De Moor, *Subspace Identification for Linear Systems*,
    Kluwer, 1996, ch. 3 pp. 57-93 (stochastic realisation), ch. 4 pp. 95-130 (combined
    algorithms, weightings). M. Verhaegen and V. Verdult, *Filtering and System
    Identification*, Cambridge, 2007, ch. 9, pp. 292-337.
    """
    t_start = time.perf_counter()
    timings: dict[str, float] = {}

    def tick(name: str, frac: float) -> None:
        timings[name] = time.perf_counter() - t_start - sum(timings.values())
        if progress is not None:
            progress(frac)

    dt = float(dt_s)
    if not math.isfinite(dt) or dt <= 0:
        raise DimensionError(f"dt_s must be a positive number of seconds, got {dt_s}")
    if weighting not in _WEIGHTINGS:
        raise IdentificationError(
            f"weighting is {weighting!r}, expected one of {', '.join(_WEIGHTINGS)}"
        )
    us, ys = _validate(u, y)
    m, p = us[0].shape[0], ys[0].shape[0]
    if order is not None and (int(order) != order or order < 1):
        raise IdentificationError(f"order must be a positive integer, got {order}")
    if decimation is not None and (int(decimation) != decimation or decimation < 1):
        raise IdentificationError(f"decimation must be a positive integer, got {decimation}")
    fs = 1.0 / dt

    # scale: identification is done in unit-variance channels; the subspace step sees
    # centred data, the later steps fit each segment's offset (exact for data at rest)
    uc = [a - a.mean(axis=1, keepdims=True) for a in us]
    yc = [b - b.mean(axis=1, keepdims=True) for b in ys]
    su = np.sqrt(np.mean(np.hstack(uc) ** 2, axis=1))
    sy = np.sqrt(np.mean(np.hstack(yc) ** 2, axis=1))
    su[su == 0] = 1.0
    sy[sy == 0] = 1.0
    uc = [a / su[:, None] for a in uc]
    yc = [b / sy[:, None] for b in yc]
    us = [a / su[:, None] for a in us]
    ys = [b / sy[:, None] for b in ys]

    band, band_dec = _band_hz(uc, yc, fs)
    q = int(decimation) if decimation is not None else max(1, int(fs / (4.0 * band_dec)))
    ud = [_decimate(a, q) for a in uc]
    yd = [_decimate(b, q) for b in yc]
    dtq = dt * q
    n_dec = [a.shape[1] for a in ud]
    tick("prepare", 0.1)

    n_choice: tuple[int, str, FloatArray, FloatArray, int] | None = None
    if order is None:
        n_choice = _choose_order(ud, yd, 60)
    if horizon is None:
        # four times the order's block rows: the slow modes need the span, and the
        # Gram matrix costs only (2 i (m + p))^2 N
        n_req = n_choice[0] if n_choice is not None else int(order or 10)
        i = max(math.ceil(4 * n_req / p), 15)
        i = int(min(i, max(2, (max(n_dec) + 1) // (4 * (m + p) + 2))))
    else:
        i = int(horizon)
        if i != horizon or i < 1:
            raise IdentificationError(f"horizon must be a positive integer, got {horizon}")
    cols = sum(max(0, nd - 2 * i + 1) for nd in n_dec)
    need = 2 * i * (m + p)
    if cols < need:
        raise IdentificationError(
            f"too few samples for horizon {i}: the block Hankel matrix has {cols} columns "
            f"but needs at least {need} (2 i (m + p)); segments have "
            f"{[a.shape[1] for a in us]} samples ({n_dec} after decimation by {q})"
        )
    n_max = i * p
    if order is not None and order > n_max - 1:
        raise IdentificationError(
            f"order {order} is above what the data support with horizon {i}: "
            f"at most {n_max - 1} (i p - 1); give a longer horizon or a lower order"
        )
    U, s = _subspace(ud, yd, i, weighting)
    if n_choice is not None:
        n, reason = min(n_choice[0], n_max - 1), n_choice[1]
    else:
        n, reason = int(order or 0), "given by the caller"
    tick("subspace", 0.35)

    lam, shapes = _poles_from_gamma(U, s, n, p)
    poles, shapes = _select_poles(lam, shapes, dtq, enforce_stability)
    iters = 0
    if refine and np.any(~poles.real):
        # bins up to the band edge, or a little above the fastest mode inside it
        f_modes = np.abs(poles.s[~poles.real]) / (2 * math.pi)
        f_modes = f_modes[f_modes < band]
        f_hi = min(0.98 * fs / 2.0, 1.15 * band)
        if f_modes.size:
            f_hi = min(f_hi, max(1.3 * float(np.max(f_modes)), 0.5 * band))
        sp = _spectra(us, ys, dt, f_hi)
        s_max = 2.0 * math.pi * f_hi
        s_sub = poles.s.copy()
        W = _weights(sp, poles, dt, smooth_hz=0.05, flat=True)
        poles, iters, _ = _refine(sp, poles, dt, max(2, max_iterations // 3), s_max, W)
        W = _weights(sp, poles, dt, smooth_hz=0.05)
        poles, it1, cost = _refine(sp, poles, dt, max_iterations, s_max, W)
        iters += it1
        lay = _layout(poles, m, len(sp))
        for _ in range(max_inserted_modes):
            f_all, _, cost = _missing_mode(sp, poles, dt, lay, W)
            accepted = False
            # a batch of the strongest coherence peaks first, else the strongest alone
            for k_try in sorted({min(3, len(f_all), len(poles.s) // 2), 1}, reverse=True):
                f_miss = f_all[:k_try]
                if not f_miss:
                    break
                out = _least_needed(sp, poles, dt, W, len(f_miss))
                cand, cand_shapes, changed = _swap(poles, shapes, out, f_miss[: len(out)])
                trial, it2, c_new = _refine(sp, cand, dt, max(2, max_iterations // 3), s_max, W)
                iters += it2
                # Akaike: each swap must pay for a mode's poles, residues and transients
                n_par = (2 + 2 * m * p + 2 * len(sp) * p) * len(out)
                if cost - c_new > 2.0 * n_par * cost / sum(w.size for w in W):
                    accepted = True
                    break
            if not accepted:
                break
            keep_sub = np.ones(len(poles.s), dtype=bool)
            for sl in out:
                if len(sl) == 2:
                    keep_sub[list(sl)] = False
            n_added = len(trial.s) - int(keep_sub.sum())
            s_sub = np.concatenate([s_sub[keep_sub], np.zeros(n_added, dtype=np.complex128)])
            s_sub[changed] = trial.s[changed]
            poles, shapes = trial, cand_shapes
            lay = _layout(poles, m, len(sp))
        # modes the inputs do not excite carry the noise dynamics the subspace step saw
        _, contrib, _ = _missing_mode(sp, poles, dt, lay, W)
        idle = contrib < 1e-3 * max(float(np.max(contrib)), 1e-300)
        # ... but not closer to the unit circle than a damping of 0.1 % (1 mHz for a
        # real pole): an undamped noise mode would only slow the Kalman filter down
        back = s_sub.copy()
        w = np.abs(back)
        back.real = np.where(
            poles.real, np.minimum(back.real, -2e-3 * math.pi), np.minimum(back.real, -1e-3 * w)
        )
        poles = _Poles(np.where(idle, back, poles.s), poles.real)
        poles = _resolution_floor(poles, max(x.duration_s for x in sp))
    tick("refine", 0.75)

    A, B, C, D, res_segs = _realise(us, ys, poles, shapes, dt)
    err = np.sqrt(sum(np.sum(r**2, axis=1) for r in res_segs))
    ref = np.sqrt(sum(np.sum(b**2, axis=1) for b in ys))
    fit = 100.0 * (1.0 - err / np.maximum(ref, 1e-300))
    tick("native", 0.85)
    K, Re, noise_reason = _stochastic(A, C, res_segs, _blocks(poles))
    tick("stochastic", 1.0)

    # undo the scaling: y = Sy y', u = Su u'
    Bs = B / su[None, :]
    Cs = C * sy[:, None]
    Ds = D * sy[:, None] / su[None, :]
    Ks = K / sy[None, :]
    Rs = Re * sy[:, None] * sy[None, :]
    model = StateSpaceModel(
        A=A,
        B=Bs,
        C=Cs,
        D=Ds,
        dt_s=dt,
        K=Ks,
        noise_covariance=0.5 * (Rs + Rs.T),
        input_names=tuple(input_names or ()),
        output_names=tuple(output_names or ()),
        name="n4sid",
        metadata={
            "method": f"n4sid/{weighting}",
            "decimation": q,
            "horizon": i,
            "noise_model": noise_reason,
        },
    )
    return IdentificationResult(
        model=model,
        singular_values=np.asarray(s, dtype=np.float64),
        order=n,
        order_reason=reason,
        horizon=i,
        weighting=weighting,
        decimation=q,
        band_hz=band,
        fit_percent=np.asarray(fit, dtype=np.float64),
        refinement_iterations=iters,
        timings_s=timings,
        canonical_correlations=None if n_choice is None else n_choice[2],
        order_criterion=None if n_choice is None else n_choice[3],
    )
