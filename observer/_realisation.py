"""Step 4 of :func:`observer.n4sid`: the model at the data's own rate.

Continuous poles ``s`` map exactly to ``z = exp(s dt)``; the residues, ``D``, each
segment's offset and initial state are re-estimated by linear least squares in the time
domain (each mode simulated with ``scipy.signal.lfilter``). Each mode's residue matrix
is kept at the lowest rank the data support (:func:`_residue_rank`, counting the
residual's effective samples, :func:`_effective_samples`): rank one for a classically
damped mode, more for close or repeated modes the pole stands for, as repeated 2x2 (or
1x1) blocks of ``A``.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as la
import scipy.signal as sig
from numpy.typing import NDArray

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
from ._model_fit import fit_percent, simulation_residuals
from ._subspace_data import _Data
from .types import ComplexArray, FloatArray

_Mats = tuple[FloatArray, FloatArray, FloatArray, FloatArray]


def _realise(
    us: list[FloatArray],
    ys: list[FloatArray],
    poles: _Poles,
    shapes: ComplexArray,
    dt: float,
    *,
    rank_one: bool = False,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, str, int, _Mats | None]:
    """Build A, B, C, D at rate dt in real block form, and say which residue ranks were kept.

    Residues, feed-through and initial states by linear least squares in the time
    domain; each mode's residue matrix is reduced to the rank of :func:`_residue_rank`
    (one block per rank), modes the inputs do not excite keep the subspace step's
    output shape. With ``rank_one`` every residue is truncated to rank one (the model has
    the poles' number of states). Returns the matrices, the account of the ranks, the
    number of parameters the ranks above one add (``2 r (p + m - r) - 2 (p + m - 1)``
    per complex mode of rank ``r``, half for a real pole) and, when that is above zero,
    the same fit's rank-one model (what ``rank_one`` returns: the caller's test of the
    ranks needs it, and the regression is most of the cost).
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
    rows = sum(r.shape[0] for r in fit.res)
    rss = sum(np.sum(r**2, axis=0) for r in fit.res)
    # the residual's variance per effective sample: lightly damped motion the model
    # leaves in the residual (ground-driven modes, modes above the order) is coloured,
    # and counting its samples as independent would keep every residue at full rank
    n_eff = _effective_samples(fit.res)
    sigma2 = np.maximum(rss / max(rows - lay.n_cols, 1), 1e-300) * rows / n_eff
    price = math.log(max(float(np.mean(n_eff)), 2.0))
    closest = (0.0, "")
    scale_y = math.sqrt(sum(float(np.sum(y**2)) for y in ys)) + 1e-300
    modes: list[list[tuple[ComplexArray, ComplexArray]]] = []
    kept: list[str] = []
    extra = 0
    for k, rk in enumerate(poles.real):
        sl = lay.in_slices[k]
        bk = beta[sl]  # rows: (input j, tap) pairs, cols: outputs
        Mk = _mode_gram(blocks, sl)
        weak = math.sqrt(max(float(np.sum(bk * (Mk @ bk))), 0.0)) < 1e-6 * scale_y
        # residues of u / (z - lam), (p, m): real for a real pole
        R: ComplexArray = (bk if rk else bk[0::2] + 1j * bk[1::2]).T.astype(np.complex128)
        if weak:
            comps = [(_unit(shapes[:, k]), np.zeros(m, dtype=np.complex128))]
        else:
            r, why, ratio = (
                (1, "", 0.0) if rank_one else _residue_rank(R, Mk, sigma2, price, bool(rk))
            )
            f_hz = abs(poles.s[k]) / (2 * math.pi)
            if r == 1 and ratio > closest[0]:
                closest = (ratio, f"{f_hz:.4g} Hz")
            Ur, sv, Vh = np.linalg.svd(R, full_matrices=False)
            comps = [(Ur[:, j], sv[j] * Vh[j]) for j in range(r)]
            if r > 1:
                extra += (r * (p + m - r) - (p + m - 1)) * (1 if rk else 2)
                kept.append(f"{f_hz:.4g} Hz rank {r} ({why})")
        modes.append(comps)
    D = beta[lay.d_slice].T
    A, B, C = _assemble(lam, poles.real, modes)
    one = (*_assemble(lam, poles.real, [c[:1] for c in modes]), D) if extra else None
    counted = (
        f"chi2 against log(N_eff) = {price:.3g} per degree of freedom, the residual's "
        f"{float(np.mean(n_eff)):.4g} effective samples of {rows}"
    )
    step = _ranks_step(len(poles.s), kept, rank_one, counted, closest, C.shape[1])
    return A, B, C, D, step, extra, one


def _assemble(
    lam: ComplexArray, real: NDArray[np.bool_], modes: list[list[tuple[ComplexArray, ComplexArray]]]
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Real block form: one 1x1 (real pole) or 2x2 block per ``(c, b)`` component of a mode."""
    cols_A: list[FloatArray] = []
    rows_B: list[FloatArray] = []
    cols_C: list[FloatArray] = []
    for lk, rk, comps in zip(lam, real, modes, strict=True):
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
    return A, np.vstack(rows_B), np.hstack(cols_C)


def _ranks_step(
    n_modes: int,
    kept: list[str],
    rank_one: bool,
    counted: str,
    closest: tuple[float, str],
    n_states: int,
) -> str:
    """Say which residue ranks were kept, for the result's ``steps``."""
    if kept:
        step = (
            f"residues of rank one for {n_modes - len(kept)} of {n_modes} modes; "
            f"{len(kept)} keep more, the data supporting it (close or repeated modes, "
            f"{n_states} states; {counted}): " + "; ".join(kept)
        )
    elif rank_one:
        step = (
            f"residues of rank one for all {n_modes} modes (one state pair per mode): "
            "truncated as asked (residue_ranks='one'), the model keeps the order's states"
        )
    else:
        step = f"residues of rank one for all {n_modes} modes (one state pair per mode): " + (
            f"no truncation raised the residual above its price ({counted}; closest: "
            f"{closest[1]} at {closest[0]:.2g} of its price)"
            if closest[1]
            else "one input or one output, every residue is of rank one"
        )
    return step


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


def _effective_samples(res: tuple[FloatArray, ...]) -> FloatArray:
    """Effective number of independent samples of each output's residual, (p,).

    ``N_eff = N / sum_k rho_k^2`` over all lags (Bartlett 1946; Bayley & Hammersley
    1946, *J. R. Stat. Soc. Suppl.* 8, 184), the number of independent samples with the
    same variance of the residual's sum of squares: ``N`` for white residuals, a few
    per resonance bandwidth for residuals dominated by lightly damped motion. By
    Parseval ``sum_k rho_k^2 = mean(S^2) / mean(S)^2`` for the residual's spectrum
    ``S``, estimated by Welch's method on segments of ``N / 8`` samples (at most 8192,
    a power of two: constants in samples, not seconds).
    """
    p = res[0].shape[1]
    num = np.zeros(p)
    total = sum(e.shape[0] for e in res)
    for e in res:
        N = e.shape[0]
        L = int(2 ** max(4, min(13, math.floor(math.log2(max(N // 8, 16))))))
        if N < L:
            num += N
            continue
        _, S = sig.welch(e, nperseg=L, axis=0, detrend=False)
        flat = np.mean(S, axis=0) ** 2 / np.maximum(np.mean(S**2, axis=0), 1e-300)
        num += N * flat
    out: FloatArray = np.clip(num, 1.0, float(total))
    return out


def _residue_rank(
    R: ComplexArray, Mk: FloatArray, sigma2: FloatArray, price: float, real: bool
) -> tuple[int, str, float]:
    """Lowest rank of one mode's residue matrix ``R`` (p, m) that the data support.

    A classically damped mode with a well separated pole has a rank-one residue
    ``c b^T``; two close or repeated modes that one pole stands for do not. Truncating
    ``R`` to rank ``r`` (its SVD) raises the residual sum of squares of output ``l`` by
    ``d_l^T M d_l`` (``d`` the change of the mode's coefficients, ``M`` their Gram
    matrix; the other coefficients held, so this bounds the refitted rise from above).
    In units of each output's residual variance ``sigma2`` the rise is a chi-square
    statistic with ``2 (p - r)(m - r)`` degrees of freedom (half for a real pole) when
    the true rank is ``r``; rank ``r`` is kept when the statistic is below Schwarz's
    price ``price`` per degree of freedom (Seber & Lee 2003, *Linear Regression
    Analysis*, sec. 4.2 for the rise; Schwarz 1978, *Ann. Statist.* 6, 461 for the
    price). The caller passes the variance per effective sample and ``log(N_eff)``
    (:func:`_effective_samples`): with white residuals the plain chi-square and
    ``log(N)``; with coloured ones (on the bench plant, the ground-driven motion and
    the modes above the order: 1,000 effective samples of 270,000) the statistic
    shrinks by ``N_eff / N``, as it would for ``N_eff`` independent samples.
    Returns the rank, its numbers and the rank-one test's statistic over its price.
    """
    p, m = R.shape
    full = min(p, m)
    if full == 1:
        return 1, "", 0.0
    Ur, sv, Vh = np.linalg.svd(R, full_matrices=False)
    why = ""
    first = 0.0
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
        first = first or stat / bound
        if stat <= bound:
            return r, why, first
        why = f"rank {r} would raise the residual by chi2 {stat:.3g}, its price {bound:.3g}"
    return full, why, first


def _unit(v: ComplexArray) -> ComplexArray:
    nv = float(np.linalg.norm(v))
    out: ComplexArray = v / nv if nv > 0 else np.ones_like(v) / math.sqrt(len(v))
    return out


def _best_realisation(
    data: _Data,
    variants: list[tuple[str, _Poles, ComplexArray]],
    dt: float,
    *,
    rank_one: bool,
) -> tuple[
    tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    list[FloatArray],
    FloatArray,
    list[str],
]:
    """Realise each pole set, keep the one whose returned model fits best.

    ``variants`` runs from the most processed (refined, damping floors) to the least
    (the subspace step's poles); a step is kept only when its model's mean simulation
    fit on the estimation data is not lower (ties keep it). Returns the matrices, the
    residual per segment, the fit per output and the steps' account (the kept variant,
    the residue ranks).
    """
    best: tuple[float, int] | None = None
    out = []
    for k, (_, poles, shapes) in enumerate(variants):
        A, B, C, D, ranks, extra, one = _realise(
            data.us, data.ys, poles, shapes, dt, rank_one=rank_one
        )
        res = simulation_residuals(A, B, C, D, data.us, data.ys)
        if one is not None:
            # the ranks above one must pay for their parameters in the returned model's
            # own simulation fit, not only in the residual of the linear fit
            A1, B1, C1, D1 = one
            res1 = simulation_residuals(A1, B1, C1, D1, data.us, data.ys)
            pays, why = _ranks_pay(res1, res, extra)
            if not pays:
                A, B, C, D, res = A1, B1, C1, D1, res1
                ranks = f"residues of rank one for all {len(poles.s)} modes: {why}"
            else:
                ranks += f"; {why}"
        fit = fit_percent(res, data.ys)
        out.append(((A, B, C, D), res, fit, ranks))
        score = float(np.mean(fit))
        if best is None or score > best[0] + 1e-9:
            best = (score, k)
    assert best is not None
    k = best[1]
    scores = ", ".join(
        f"{label} {float(np.mean(o[2])):.2f} %"
        for (label, _, _), o in zip(variants, out, strict=True)
    )
    steps = [f"{variants[k][0]} kept (mean simulation fit on the estimation data: {scores})"]
    mats, res, fit, ranks = out[k]
    steps.append(ranks)
    return mats, res, fit, steps


def _ranks_pay(res_one: list[FloatArray], res: list[FloatArray], extra: int) -> tuple[bool, str]:
    """Whether residues above rank one pay for their ``extra`` parameters in simulation.

    Schwarz's criterion on the two models' simulation residuals (per segment, (p, N)),
    counted in the residual's effective samples (:func:`_effective_samples`):
    ``sum_l N_eff,l log(RSS_one,l / RSS_l) > extra log(N_eff)``. On the bench plant's
    600 s experiments at order 30 the per-mode test keeps rank 3 at poles near Nyquist
    (quasi-static terms of the modes above the order) for 0.01 points of fit.
    """
    n_eff = _effective_samples(tuple(r.T for r in res))
    rss1 = sum(np.sum(r**2, axis=1) for r in res_one)
    rss = np.maximum(sum(np.sum(r**2, axis=1) for r in res), 1e-300)
    gain = float(np.sum(n_eff * np.log(np.maximum(rss1, 1e-300) / rss)))
    price = extra * math.log(max(float(np.mean(n_eff)), 2.0))
    pays = gain > price
    verb = "pay" if pays else "do not pay"
    why = (
        f"the ranks above one {verb} for their {extra} parameters in the simulation fit "
        f"(Schwarz: gain {gain:.3g} against price {price:.3g} in "
        f"{float(np.mean(n_eff)):.4g} effective samples)"
    )
    return pays, why
