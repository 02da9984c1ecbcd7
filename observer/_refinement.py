"""Step 3 of :func:`observer.n4sid`: output-error refinement of the continuous poles.

At the native rate in the frequency domain, by variable projection (Golub & Pereyra 2003,
*Inverse Problems* 19, R1-R26, Kaufman's Jacobian): for fixed poles the per-mode residues,
the feed-through and the transients enter linearly and are projected out, and
Levenberg-Marquardt moves the poles. A first pass weights each output by its residual
RMS, the second weights each bin by the inverse of the smoothed residual. Peaks of
input-residual coherence mark missed modes (:mod:`observer._insertion`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ._frequency_fit import _fproject, _mode_parts, _Spectra, _spectra, _weights
from ._insertion import _least_needed, _missing_mode, _swap
from ._modal_regression import (
    _Fit,
    _group_rise,
    _lam,
    _Layout,
    _layout,
    _mode_columns,
    _Poles,
    _ri,
    _s_of,
)
from .types import ComplexArray, FloatArray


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
    for it in range(1, max_iter + 1):  # noqa: B007
        J = _jacobian(sp, s, theta, pairs, lay, fit, dt, W)
        rv = np.concatenate([r.ravel() for r in fit.res])
        step_out = _lm_step(sp, poles, s, theta, pairs, lay, W, J, rv, cost, mu, dt, (lo, hi))
        if step_out is None:
            break
        theta, s, fit, cost, mu, rel = step_out
        if rel < 1e-5:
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


def _jacobian(
    sp: list[_Spectra],
    s: ComplexArray,
    theta: FloatArray,
    pairs: NDArray[np.intp],
    lay: _Layout,
    fit: _Fit,
    dt: float,
    W: list[FloatArray],
) -> FloatArray:
    """Kaufman's variable-projection Jacobian ``-P_perp (dPhi / dtheta) beta``.

    Rows follow the stacked weighted residuals (bin, output), columns the pair
    parameters (log natural frequency, damping ratio) of each live pair.
    """
    p = sp[0].Y.shape[1]
    npar = 2 * len(pairs)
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
    J: FloatArray = -np.vstack([G.reshape(-1, npar) for G in Gs])
    return J


def _lm_step(
    sp: list[_Spectra],
    poles: _Poles,
    s: ComplexArray,
    theta: FloatArray,
    pairs: NDArray[np.intp],
    lay: _Layout,
    W: list[FloatArray],
    J: FloatArray,
    rv: FloatArray,
    cost: float,
    mu: float,
    dt: float,
    bounds: tuple[FloatArray, FloatArray],
) -> tuple[FloatArray, ComplexArray, _Fit, float, float, float] | None:
    """One Levenberg-Marquardt step (Marquardt's diagonal scaling), up to ten damping tries.

    Returns the accepted ``(theta, s, fit, cost, mu, relative decrease)``, or None when
    no damping lowers the cost.
    """
    JTJ = J.T @ J
    JTr = J.T @ rv
    dg = np.diag(JTJ)
    dg = np.maximum(dg, 1e-8 * max(float(np.max(dg)), 1e-300))
    for _ in range(10):
        try:
            step = -np.linalg.solve(JTJ + mu * np.diag(dg), JTr)
        except np.linalg.LinAlgError:
            mu *= 10
            continue
        if not np.all(np.isfinite(step)):
            mu *= 10
            continue
        thn = np.clip(theta + step.reshape(-1, 2), bounds[0], bounds[1])
        sn = s.copy()
        sn[pairs] = _s_of(thn)
        _, fn = _fproject(sp, _lam(sn, dt), poles, lay, W)
        cn = float(sum(np.sum(r**2) for r in fn.res))
        if cn < cost:
            return thn, sn, fn, cn, max(mu / 5, 1e-10), (cost - cn) / cost
        mu *= 5
    return None


def _refine_poles(
    us: list[FloatArray],
    ys: list[FloatArray],
    poles: _Poles,
    shapes: ComplexArray,
    dt: float,
    band: float,
    max_iterations: int,
    max_inserted_modes: int,
) -> tuple[_Poles, _Poles, ComplexArray, int]:
    """Step 3 of :mod:`observer.subspace`: refine the poles, insert missed modes.

    Two output-error passes (flat output weights, then the inverse smoothed residual),
    rounds of missed-mode insertion, then the modes the inputs do not excite go back to
    the subspace step's poles (damped at least 0.1 %) and every pair is held at the
    record's resolution. Returns the poles, the same before those damping floors, their
    output shapes and the LM steps taken.
    """
    fs = 1.0 / dt
    # bins up to the band edge, or a little above the fastest mode inside it
    f_modes = np.abs(poles.s[~poles.real]) / (2 * math.pi)
    f_modes = f_modes[f_modes < band]
    f_hi = min(0.98 * fs / 2.0, 1.15 * band)
    if f_modes.size:
        f_hi = min(f_hi, max(1.3 * float(np.max(f_modes)), 0.5 * band))
    sp = _spectra(us, ys, dt, f_hi)
    s_max = 2.0 * math.pi * f_hi
    s_sub = poles.s.copy()
    W = _weights(sp, poles, dt, flat=True)
    poles, iters, _ = _refine(sp, poles, dt, max(2, max_iterations // 3), s_max, W)
    W = _weights(sp, poles, dt)
    poles, it1, _ = _refine(sp, poles, dt, max_iterations, s_max, W)
    iters += it1
    for _ in range(max_inserted_modes):
        step, it2 = _insert_round(sp, poles, shapes, s_sub, dt, W, max_iterations, s_max)
        iters += it2
        if step is None:
            break
        poles, shapes, s_sub = step
    # modes the inputs do not excite carry the noise dynamics the subspace step saw
    lay = _layout(poles, sp[0].U.shape[0], len(sp))
    _, contrib, _ = _missing_mode(sp, poles, dt, lay, W)
    idle = contrib < 1e-3 * max(float(np.max(contrib)), 1e-300)
    # ... but not closer to the unit circle than a damping of 0.1 % (a real pole: a
    # corner at 2 / T, 1.1 mHz for 1800 s): an undamped noise mode would only slow the
    # Kalman filter down
    T = max(x.duration_s for x in sp)
    back = s_sub.copy()
    w = np.abs(back)
    back.real = np.where(
        poles.real, np.minimum(back.real, -4.0 * math.pi / T), np.minimum(back.real, -1e-3 * w)
    )
    unfloored = poles
    poles = _Poles(np.where(idle, back, poles.s), poles.real)
    poles = _resolution_floor(poles, T)
    return poles, unfloored, shapes, iters


def _insert_round(
    sp: list[_Spectra],
    poles: _Poles,
    shapes: ComplexArray,
    s_sub: ComplexArray,
    dt: float,
    W: list[FloatArray],
    max_iterations: int,
    s_max: float,
) -> tuple[tuple[_Poles, ComplexArray, ComplexArray] | None, int]:
    """One round of missed-mode insertion (None when no swap pays for itself).

    Peaks of input-residual coherence replace the slots whose removal costs least, a
    batch of the strongest peaks first, else the strongest alone; a swap is kept when
    Akaike's criterion agrees. Returns the poles, shapes, the subspace poles aligned to
    them (the new pairs at 0), and the LM steps taken (failed trials included).
    """
    m = sp[0].U.shape[0]
    lay = _layout(poles, m, len(sp))
    f_all, _, cost = _missing_mode(sp, poles, dt, lay, W)
    iters = 0
    for k_try in sorted({min(3, len(f_all), len(poles.s) // 2), 1}, reverse=True):
        f_miss = f_all[:k_try]
        if not f_miss:
            break
        out = _least_needed(sp, poles, dt, W, len(f_miss))
        cand, cand_shapes, changed = _swap(poles, shapes, out, f_miss[: len(out)])
        trial, it2, c_new = _refine(sp, cand, dt, max(2, max_iterations // 3), s_max, W)
        iters += it2
        # Akaike: each swap must pay for a mode's poles, residues and transients
        n_par = (2 + 2 * m * sp[0].Y.shape[1] + 2 * len(sp) * sp[0].Y.shape[1]) * len(out)
        if cost - c_new > 2.0 * n_par * cost / sum(w.size for w in W):
            keep_sub = np.ones(len(poles.s), dtype=bool)
            for sl in out:
                if len(sl) == 2:
                    keep_sub[list(sl)] = False
            n_added = len(trial.s) - int(keep_sub.sum())
            s_new = np.concatenate([s_sub[keep_sub], np.zeros(n_added, dtype=np.complex128)])
            s_new[changed] = trial.s[changed]
            return (trial, cand_shapes, s_new), iters
    return None, iters
