"""Step 4 of :func:`observer.n4sid`: the model at the data's own rate.

Continuous poles ``s`` map exactly to ``z = exp(s dt)``; the residues, ``D``, each
segment's offset and initial state are re-estimated by linear least squares in the time
domain (each mode simulated with ``scipy.signal.lfilter``). Each mode's residue matrix
is kept at the lowest rank the data support (:func:`_residue_rank`): rank one for a
classically damped mode, more for close or repeated modes the pole stands for, as
repeated 2x2 (or 1x1) blocks of ``A``.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as la

from ._modal_regression import (
    _active_cols,
    _Block,
    _lam,
    _layout,
    _live_inputs,
    _Poles,
    _project,
    _tphi,
)
from .types import ComplexArray, FloatArray


def _realise(
    us: list[FloatArray],
    ys: list[FloatArray],
    poles: _Poles,
    shapes: ComplexArray,
    dt: float,
    *,
    rank_one: bool = False,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, str]:
    """Build A, B, C, D at rate dt in real block form, and say which residue ranks were kept.

    Residues, feed-through and initial states by linear least squares in the time
    domain; each mode's residue matrix is reduced to the rank of :func:`_residue_rank`
    (one block per rank), modes the inputs do not excite keep the subspace step's
    output shape. With ``rank_one`` (the caller gave the order: the model has that many
    states, as asked) every residue is truncated to rank one.
    """
    m = us[0].shape[0]
    lay = _layout(poles, m, len(us))
    lam = _lam(poles.s, dt)
    blocks = []
    for g, (u, y) in enumerate(zip(us, ys, strict=True)):
        idx = _active_cols(lay, g, _live_inputs(u), offset=True)
        blocks.append(_Block(_tphi(u, lam, poles, lay, g)[:, idx], idx, y.T, None))
    fit = _project(blocks, lay.n_cols, refine_steps=2)
    beta = fit.beta
    rows = sum(r.shape[0] for r in fit.res)
    rss = sum(np.sum(r**2, axis=0) for r in fit.res)
    sigma2 = np.maximum(rss / max(rows - lay.n_cols, 1), 1e-300)
    price = math.log(max(rows, 2))
    scale_y = math.sqrt(sum(float(np.sum(y**2)) for y in ys)) + 1e-300
    cols_A: list[FloatArray] = []
    rows_B: list[FloatArray] = []
    cols_C: list[FloatArray] = []
    kept: list[str] = []
    for k, (lk, rk) in enumerate(zip(lam, poles.real, strict=True)):
        sl = lay.in_slices[k]
        bk = beta[sl]  # rows: (input j, tap) pairs, cols: outputs
        Mk = _mode_gram(blocks, sl)
        weak = math.sqrt(max(float(np.sum(bk * (Mk @ bk))), 0.0)) < 1e-6 * scale_y
        # residues of u / (z - lam), (p, m): real for a real pole
        R: ComplexArray = (bk if rk else bk[0::2] + 1j * bk[1::2]).T.astype(np.complex128)
        if weak:
            comps = [(_unit(shapes[:, k]), np.zeros(m, dtype=np.complex128))]
        else:
            r, why = (1, "") if rank_one else _residue_rank(R, Mk, sigma2, price, bool(rk))
            Ur, sv, Vh = np.linalg.svd(R, full_matrices=False)
            comps = [(Ur[:, j], sv[j] * Vh[j]) for j in range(r)]
            if r > 1:
                f_hz = abs(poles.s[k]) / (2 * math.pi)
                kept.append(f"{f_hz:.4g} Hz rank {r} ({why})")
        for cvec, bvec in comps:
            if rk:
                cols_A.append(np.array([[lk.real]]))
                rows_B.append(np.real(bvec)[None, :])
                cols_C.append(np.real(cvec)[:, None])
                continue
            cols_A.append(np.array([[lk.real, -lk.imag], [lk.imag, lk.real]]))
            rows_B.append(np.vstack([bvec.real, bvec.imag]))
            cols_C.append(np.column_stack([2 * cvec.real, -2 * cvec.imag]))
    A = np.asarray(la.block_diag(*cols_A), dtype=np.float64)
    B = np.vstack(rows_B)
    C = np.hstack(cols_C)
    D = beta[lay.d_slice].T
    n_modes = len(poles.s)
    if kept:
        step = (
            f"residues of rank one for {n_modes - len(kept)} of {n_modes} modes; "
            f"{len(kept)} keep more, the data supporting it (close or repeated modes, "
            f"{C.shape[1]} states): " + "; ".join(kept)
        )
    elif rank_one:
        step = (
            f"residues of rank one for all {n_modes} modes (one state pair per mode): "
            "the order was given, so the model keeps that many states"
        )
    else:
        step = (
            f"residues of rank one for all {n_modes} modes (one state pair per mode): "
            f"no truncation raised the residual above its price"
        )
    return A, B, C, D, step


def _mode_gram(blocks: list[_Block], sl: slice) -> FloatArray:
    """Gram matrix of one mode's input-response columns over every segment, (w, w)."""
    w = sl.stop - sl.start
    M = np.zeros((w, w))
    for b in blocks:
        mask = (b.idx >= sl.start) & (b.idx < sl.stop)
        if np.any(mask):
            P = b.Phi[:, mask]
            loc = b.idx[mask] - sl.start
            M[np.ix_(loc, loc)] += P.T @ P
    return M


def _residue_rank(
    R: ComplexArray, Mk: FloatArray, sigma2: FloatArray, price: float, real: bool
) -> tuple[int, str]:
    """Lowest rank of one mode's residue matrix ``R`` (p, m) that the data support.

    A classically damped mode with a well separated pole has a rank-one residue
    ``c b^T``; two close or repeated modes that one pole stands for do not. Truncating
    ``R`` to rank ``r`` (its SVD) raises the residual sum of squares of output ``l`` by
    ``d_l^T M d_l`` (``d`` the change of the mode's coefficients, ``M`` their Gram
    matrix; the other coefficients held, so this bounds the refitted rise from above).
    In units of each output's residual variance the rise is a chi-square statistic with
    ``2 (p - r)(m - r)`` degrees of freedom (half for a real pole) when the true rank
    is ``r``; rank ``r`` is kept when the statistic is below Schwarz's price
    ``log(N)`` per degree of freedom (Seber & Lee 2003, *Linear Regression Analysis*,
    sec. 4.2 for the rise; Schwarz 1978, *Ann. Statist.* 6, 461 for the price).
    Returns the rank and its numbers.
    """
    p, m = R.shape
    full = min(p, m)
    if full == 1:
        return 1, ""
    Ur, sv, Vh = np.linalg.svd(R, full_matrices=False)
    why = ""
    for r in range(1, full):
        dR = (Ur[:, r:] * sv[r:]) @ Vh[r:]
        if real:
            d = dR.real.T
        else:
            d = np.empty((2 * m, p))
            d[0::2] = dR.real.T
            d[1::2] = dR.imag.T
        stat = float(np.sum(np.sum(d * (Mk @ d), axis=0) / sigma2))
        bound = price * (p - r) * (m - r) * (1 if real else 2)
        if stat <= bound:
            return r, why
        why = f"rank {r} would raise the residual by chi2 {stat:.3g}, its price {bound:.3g}"
    return full, why


def _unit(v: ComplexArray) -> ComplexArray:
    nv = float(np.linalg.norm(v))
    out: ComplexArray = v / nv if nv > 0 else np.ones_like(v) / math.sqrt(len(v))
    return out
