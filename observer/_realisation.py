"""Step 4 of :func:`observer.n4sid`: the model at the data's own rate.

Continuous poles ``s`` map exactly to ``z = exp(s dt)``; the residues, ``D``, each
segment's offset and initial state are re-estimated by linear least squares in the time
domain (each mode simulated with ``scipy.signal.lfilter``).
"""

from __future__ import annotations

import math

import numpy as np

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


def _unit(v: ComplexArray) -> ComplexArray:
    nv = float(np.linalg.norm(v))
    out: ComplexArray = v / nv if nv > 0 else np.ones_like(v) / math.sqrt(len(v))
    return out


def _rank_one(R: ComplexArray) -> tuple[ComplexArray, ComplexArray]:
    U, sv, Vh = np.linalg.svd(R)
    return U[:, 0].astype(np.complex128), (sv[0] * Vh[0]).astype(np.complex128)
