"""The modal regression shared by the refinement and the realisation.

Poles in continuous time (one per conjugate pair, plus the real ones), the partial-fraction
regressors of each mode in the time and frequency domains, and per-output weighted least
squares over segment blocks (kept factored for variable projection and for the cost of
dropping a group of columns).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as la
import scipy.signal as sig
from numpy.typing import NDArray

from .errors import NumericalError
from .types import ComplexArray, FloatArray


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


def _s_of(theta: FloatArray) -> ComplexArray:
    """Pair poles from (log natural frequency, damping ratio)."""
    wn = np.exp(theta[:, 0])
    z = theta[:, 1]
    out: ComplexArray = wn * (-z + 1j * np.sqrt(1.0 - z**2))
    return out


def _ri(X: ComplexArray) -> FloatArray:
    out: FloatArray = np.vstack([X.real, X.imag])
    return out


def _live_inputs(U: NDArray[Any]) -> NDArray[np.bool_]:
    e = np.sum(np.abs(U) ** 2, axis=1)
    out: NDArray[np.bool_] = e > 1e-20 * max(float(np.max(e)), 1e-300)
    return out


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
