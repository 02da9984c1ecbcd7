"""Step 5 of :func:`observer.n4sid`: the stochastic part, ``K`` and the innovation covariance.

With ``A`` and ``C`` fixed, the output-error residual's Welch spectra are fitted
(non-negative least squares, Whittle-like reweighting) by white process noise per modal
block plus white noise per output; the Kalman DARE then gives ``K`` and the innovation
covariance (Verhaegen & Verdult 2007, sec. 5.7). The covariance-sequence route through the
positive-real Riccati equation (Van Overschee & De Moor 1996, sec. 3.1.4, pp. 62-64) was
tried and breaks here: with poles at ``|z| = 0.9999`` tiny errors in ``G`` make the
spectrum negative at the resonances.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg as la
import scipy.optimize as opt
import scipy.signal as sig

from ._model_fit import fit_percent, prediction_residuals
from .types import FloatArray


def _dare_gains(
    A: FloatArray, C: FloatArray, res_segs: list[FloatArray], blocks: list[slice]
) -> tuple[list[tuple[FloatArray, FloatArray, float]], str]:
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

    Returns ``(K, innovation covariance, R scale)`` for the fitted ``R`` and for ``R``
    scaled by 1e2 to 1e6 (a filter that trusts the model more: the noise model is
    approximate when the residual holds dynamics the model lacks), and the reason.
    """
    n = C.shape[1]
    theta = _spectral_noise_fit(A, C, res_segs, blocks)
    # every mode driven a little: the unexcited ones get a finite Kalman bandwidth
    nb = len(blocks)
    theta[:nb] = np.maximum(theta[:nb], 1e-6 * max(float(np.max(theta[:nb], initial=0.0)), 1e-300))
    Q = np.zeros((n, n))
    for i, sl in enumerate(blocks):
        Q[sl, sl] = theta[i] * np.eye(sl.stop - sl.start)
    # unit-variance channels: the floor keeps R positive definite even for exact data
    var = np.maximum(np.mean(np.hstack(res_segs) ** 2, axis=1), 1e-12)
    driven = int(np.sum(theta[:nb] > 1e-5 * max(float(np.max(theta[:nb], initial=0.0)), 0.0)))
    out = []
    for scale in (1.0, 1e2, 1e4, 1e5, 1e6):
        for floor in (1e-6, 1e-4, 1e-2):
            R = scale * np.diag(np.maximum(theta[nb:], floor * var))
            got = _dare_gain(A, C, Q, R)
            if got is not None:
                out.append((got[0], got[1], scale))
                break
    return out, f"spectral noise fit: {driven} driven modes"


def _dare_gain(
    A: FloatArray, C: FloatArray, Q: FloatArray, R: FloatArray
) -> tuple[FloatArray, FloatArray] | None:
    """Kalman predictor gain and innovation covariance, None when the DARE fails."""
    try:
        with warnings.catch_warnings():
            # scipy's balancing step can warn on a cast; the residual check decides
            warnings.simplefilter("ignore", RuntimeWarning)
            P = np.asarray(la.solve_discrete_are(A.T, C.T, Q, R), dtype=np.float64)
    except (la.LinAlgError, ValueError):
        return None
    if not np.all(np.isfinite(P)):
        return None
    Re = C @ P @ C.T + R
    Re = 0.5 * (Re + Re.T)
    K = A @ P @ C.T @ la.inv(Re)
    resid = A @ P @ A.T - P + Q - K @ Re @ K.T
    ok = float(np.max(np.abs(resid))) <= 1e-6 * max(float(np.max(np.abs(P))), 1e-300)
    if ok and np.all(np.isfinite(K)) and np.max(np.abs(la.eigvals(A - K @ C))) < 1.0:
        return K, Re
    return None


def _stochastic(
    mats: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    us: list[FloatArray],
    ys: list[FloatArray],
    res_segs: list[FloatArray],
    blocks: list[slice],
) -> tuple[FloatArray, FloatArray, str, FloatArray]:
    """Choose the gain whose one-step prediction fits the estimation data best.

    Candidates: the DARE gains of :func:`_dare_gains` and ``K = 0`` (the output-error
    model, whose prediction is its simulation), so that ``K`` never makes prediction
    worse than no ``K``. The DARE gains are ranked on the window of :func:`_window` (the
    last ``max(20 n p, 10000)`` samples: the whole record for the short ones; on the
    bench's 90,000 samples one full prediction per candidate was a fifth of the
    identification's CPU), and only their best predicts the whole estimation data from
    ``x[0] = 0``, against ``K = 0`` (``res_segs``, the simulation residual). A winning
    DARE gain is then refitted from the innovations (:func:`_gain_gauss_newton`, on the
    same window) and kept when it predicts the whole record better. Returns ``K``, the innovation
    covariance (the sample covariance of the chosen predictor's errors, or the DARE's
    when no refit step was taken), the reason and the prediction fit per output.
    """
    A, B, C, D = mats
    p, n = C.shape
    cands, why = _dare_gains(A, C, res_segs, blocks)
    best_fit = fit_percent(res_segs, ys)
    r = np.hstack(res_segs)
    best = (np.zeros((n, p)), (r @ r.T) / r.shape[1], "K = 0")
    us_w, ys_w = _window(us, ys, max(20 * n * p, 10000))
    ranked = [
        float(np.mean(fit_percent(prediction_residuals(A, B, C, D, K, us_w, ys_w), ys_w)))
        for K, _, _ in cands
    ]
    if cands:
        K, Re, scale = cands[int(np.argmax(ranked))]
        fit = fit_percent(prediction_residuals(A, B, C, D, K, us, ys), ys)
        if float(np.mean(fit)) > float(np.mean(best_fit)):
            tag = "DARE" if scale == 1.0 else f"DARE with R x {scale:.0e}"
            best, best_fit = (K, Re, tag), fit
    oe = float(np.mean(fit_percent(res_segs, ys)))
    K, Re, tag = best
    if tag != "K = 0":
        Kg, steps = _gain_gauss_newton(mats, us_w, ys_w, K)
        eg = prediction_residuals(A, B, C, D, Kg, us, ys) if steps else []
        fit_g = fit_percent(eg, ys) if steps else best_fit
        if steps and float(np.mean(fit_g)) > float(np.mean(best_fit)):
            e = np.hstack(eg)
            K, Re, best_fit = Kg, (e @ e.T) / e.shape[1], fit_g
            tag += f", refitted from the innovations ({steps} Gauss-Newton steps)"
    reason = (
        f"{why}; {tag} chosen: one-step prediction fit {np.mean(best_fit):.1f} % on "
        f"the estimation data (output-error simulation {oe:.1f} %)"
    )
    return K, Re, reason, best_fit


def _window(
    us: list[FloatArray], ys: list[FloatArray], cap: int
) -> tuple[list[FloatArray], list[FloatArray]]:
    """Return the last ``cap`` samples of the record, taken from the last segments."""
    us_w: list[FloatArray] = []
    ys_w: list[FloatArray] = []
    left = cap
    for u, y in zip(us[::-1], ys[::-1], strict=True):
        if left <= 0:
            break
        k = min(left, u.shape[1])
        us_w.insert(0, u[:, -k:])
        ys_w.insert(0, y[:, -k:])
        left -= k
    return us_w, ys_w


def _spectral_noise_fit(
    A: FloatArray, C: FloatArray, res_segs: list[FloatArray], blocks: list[slice]
) -> FloatArray:
    """Block process-noise and output-noise variances ``(q_1 .. q_b, r_1 .. r_p)``.

    Non-negative least squares of the residual's Welch spectra on the model spectrum
    ``sum_i q_i |C_i (zI - A_i)^-1|^2 + r``, relative errors first, then the model's own
    level as weight (iteratively reweighted, Whittle-like).
    """
    p = C.shape[0]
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
    out: FloatArray = theta
    return out


def _gain_gauss_newton(
    mats: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    us: list[FloatArray],
    ys: list[FloatArray],
    K: FloatArray,
    max_iter: int = 4,
) -> tuple[FloatArray, int]:
    """Refit ``K`` from the innovations: Gauss-Newton on the one-step prediction error.

    With ``A, B, C, D`` fixed the predictor's error ``e`` has the sensitivity
    ``de / dK_ij = -C (zI - F)^-1 e_i e_j`` with ``F = A - K C`` (Ljung 1999, *System
    Identification*, 2nd ed., sec. 10.3, pp. 327-333): in the eigenbasis ``F = V L V^-1``
    every column is a sum of first-order filters of the innovation channels, and the
    normal equations are Gram products of those filters. Levenberg-Marquardt damped; a
    step is kept only when the predictor stays stable and the error falls. The caller
    passes the window of :func:`_window` (enough samples for ``n p`` parameters) and
    checks the result on the whole estimation data. Returns ``K`` and the steps taken.
    """
    A, B, C, D = mats
    n, p = K.shape
    e_all = prediction_residuals(A, B, C, D, K, us, ys)
    cost = float(sum(np.sum(e**2) for e in e_all))
    mu = 1e-3
    steps = 0
    for _ in range(max_iter):
        lam, V = la.eig(A - K @ C)
        W = la.inv(V)
        CV = C @ V
        Phi = np.zeros((n * p, n * p), dtype=np.complex128)
        Ge = np.zeros((n * p, p), dtype=np.complex128)
        for e in e_all:
            seg = e.astype(np.complex128)
            Fm = np.empty((seg.shape[1], n, p), dtype=np.complex128)
            for k in range(n):
                if k and lam[k].imag < 0.0 and lam[k] == np.conj(lam[k - 1]):
                    # la.eig of a real matrix lists each pair together, exactly
                    # conjugate: so are their filters of the real error
                    Fm[:, k, :] = Fm[:, k - 1, :].conj()
                    continue
                Fm[:, k, :] = sig.lfilter(
                    np.array([0.0, 1.0 + 0j]), np.array([1.0, -lam[k]]), seg, axis=1
                ).T
            Fm2 = Fm.reshape(seg.shape[1], n * p)
            Phi += Fm2.T @ Fm2
            Ge += Fm2.T @ seg.real.T
        P4 = Phi.reshape(n, p, n, p)
        H = np.einsum("kjlm,kl,ki,lh->ijhm", P4, CV.T @ CV, W, W, optimize=True)
        H = H.reshape(n * p, n * p).real
        b = -np.einsum("ok,ki,kjo->ij", CV, W, Ge.reshape(n, p, p), optimize=True).real.ravel()
        dg = np.maximum(np.diag(H), 1e-12 * max(float(np.max(np.diag(H))), 1e-300))
        moved = False
        for _ in range(12):
            try:
                Kn = K - np.linalg.solve(H + mu * np.diag(dg), b).reshape(n, p)
            except np.linalg.LinAlgError:
                mu *= 4
                continue
            if np.max(np.abs(la.eigvals(A - Kn @ C))) < 1.0:
                en = prediction_residuals(A, B, C, D, Kn, us, ys)
                cn = float(sum(np.sum(e**2) for e in en))
                if cn < cost:
                    rel = (cost - cn) / cost
                    K, e_all, cost, mu, moved = Kn, en, cn, mu / 3, True
                    steps += 1
                    break
            mu *= 4
        if not moved or rel < 1e-2:
            break
    return K, steps
