"""Output-only mode fit: Whittle maximum likelihood on a modal coordinate's periodogram.

Private to :mod:`observer.tracking`. A lightly damped mode driven by broad-band forcing has
the spectrum ``A |H(f)|^2``, ``H(f) = 1 / (f_n^2 - f^2 + 2 i zeta f_n f)``; over a band around
it, the modal coordinate's spectrum is modelled as the sum of the modes in the band plus a
power-law background (the ground seen directly by the LVDTs, the microseismic peak's skirt,
the readout noise)::

    S(f) = (f / f0)^b sum_j A_j |H_j(f)|^2 + exp(c0 + c1 ln(f / f0))

The periodogram ordinates ``P_k`` at the Fourier frequencies are asymptotically independent
exponentials of mean ``S(f_k)``, so ``sum_k ln S(f_k) + P_k / S(f_k)`` is minus the
log-likelihood (Whittle 1953, "Estimation and information in stationary time series", Ark.
Mat. 2, 423-434). The estimator is asymptotically efficient: for one isolated mode its
frequency variance reaches ``f^2 zeta / (2 pi f T)`` (the Cramer-Rao bound that Gersch 1974,
J. Sound Vib. 34, 63-79, p. 70 gives), less the share of the Fisher information that lies
outside the fitted band; :func:`band_information` gives that share. Its covariance is the
inverse of the Whittle Fisher information ``sum_k grad ln S_k grad ln S_k^T`` (Brillinger
1981, *Time Series: Data Analysis and Theory*, sec. 5.9; Pintelon & Schoukens 2012,
*System Identification: A Frequency Domain Approach*, 2nd ed., sec. 9.7).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.signal

from .types import FloatArray

__all__ = ["OVERDAMPED", "WhittleFit", "band_information", "track_whittle", "whittle_fit"]

#: Reference damping ratios from here up are noise dynamics, not resonances.
OVERDAMPED = 0.3

#: A fitted damping ratio from here up (Q under 3.3) gives no estimate: the peak is too
#: broad for its frequency to be tracked (the yaw loop damps the first torsion mode so).
DAMPED = 0.15


@dataclass(frozen=True)
class WhittleFit:
    """The fitted modes: ``frequency_hz``, ``damping_ratio``, their sigmas, and the amplitudes."""

    frequency_hz: FloatArray
    damping_ratio: FloatArray
    frequency_sigma_hz: FloatArray
    damping_sigma: FloatArray
    amplitude: FloatArray
    converged: bool


def band_information(zeta: float, lo: float, hi: float) -> float:
    """Share of a mode's frequency information inside ``[lo, hi]`` (units of its frequency).

    Near the resonance ``d ln S / d f_n`` is ``2 d / (d^2 + g^2)`` (``d = f - f_n``,
    ``g = zeta f_n``), so the information inside ``|d| < a`` over the whole line is
    ``(2 / pi) (atan(a / g) - (a / g) / (1 + (a / g)^2))``; the two sides are averaged.
    """
    g = max(zeta, 1e-9)

    def side(a: float) -> float:
        r = max(a, 0.0) / g
        return (math.atan(r) - r / (1 + r * r)) / math.pi

    return side(1.0 - lo) + side(hi - 1.0)


def _model(
    theta: FloatArray, f: FloatArray, f0: float, n_modes: int
) -> tuple[FloatArray, FloatArray]:
    """Return ``S(f_k)`` and ``d ln S_k / d theta`` (one row per parameter).

    ``theta`` per mode: ``ln A``, ``ln(f_n / f0)``, ``ln zeta``; then the forcing's slope
    ``b`` (every mode's term is multiplied by ``(f / f0)^b``: ground motion read relative
    to the ground is not white) and the background's ``c0``, ``c1``.
    """
    lf0 = np.log(f / f0)
    colour = np.exp(theta[-3] * lf0)
    bg = np.exp(theta[-2] + theta[-1] * lf0)
    S = bg.copy()
    grads = []
    for j in range(n_modes):
        la, lf, lz = theta[3 * j : 3 * j + 3]
        fn, z = f0 * math.exp(lf), math.exp(lz)
        re = fn * fn - f * f
        im = 2 * z * fn * f
        den = re * re + im * im
        Sj = math.exp(la) * colour / den
        S = S + Sj
        # d ln den / d ln fn and / d ln zeta
        grads.append((Sj, -Sj * (4 * re * fn * fn + 2 * im * im) / den, -Sj * 2 * im * im / den))
    rows = []
    for g in grads:
        rows += [g[0] / S, g[1] / S, g[2] / S]
    modes = S - bg
    rows += [modes * lf0 / S, bg / S, bg * lf0 / S]
    return S, np.vstack(rows)


def whittle_fit(
    P: FloatArray,
    f: FloatArray,
    f0: float,
    f_start: FloatArray,
    zeta_start: FloatArray,
    f_bounds: tuple[FloatArray, FloatArray],
) -> WhittleFit:
    """Fit the modes ``f_start`` (Hz) to the periodogram ``P`` at the frequencies ``f``.

    Parameters
    ----------
    P, f : (n,) arrays
        Periodogram ordinates (any consistent scale) and their frequencies, Hz, all > 0.
    f0 : float
        The frequency the background's power law is referred to.
    f_start, zeta_start : (m,) arrays
        Starting frequencies and damping ratios of the modes in the band.
    f_bounds : ((m,), (m,)) arrays
        Each mode's frequency is kept inside its bounds.

    Returns
    -------
    WhittleFit
        Sigmas from the inverse Whittle Fisher information (NaN where singular).
    """
    m = f_start.size
    p_mean = float(np.mean(P))
    Pn = P / p_mean
    edge = float(np.median(np.concatenate([Pn[:3], Pn[-3:]])))
    theta0 = []
    bounds: list[tuple[float, float]] = []
    for j in range(m):
        fj, zj = float(f_start[j]), float(np.clip(zeta_start[j], 2e-3, 0.3))
        near = np.abs(np.log(f / fj)) < max(zj, 0.01)
        peak = float(np.max(Pn[near])) if np.any(near) else float(np.max(Pn))
        a0 = max(peak - edge, 1e-3 * peak, 1e-30) * (2 * zj * fj * fj) ** 2
        theta0 += [math.log(a0), math.log(fj / f0), math.log(zj)]
        lo_b, hi_b = float(f_bounds[0][j]), float(f_bounds[1][j])
        bounds += [(-80.0, 80.0), (math.log(lo_b / f0), math.log(hi_b / f0)), (math.log(5e-4), 0.0)]
    theta0 += [0.0, math.log(max(edge, 1e-12)), 0.0]
    bounds += [(-6.0, 6.0), (-60.0, 60.0), (-12.0, 12.0)]

    def nll(theta: FloatArray) -> tuple[float, FloatArray]:
        S, G = _model(theta, f, f0, m)
        r = 1.0 - Pn / S  # d/d ln S of (ln S + P / S)
        return float(np.sum(np.log(S) + Pn / S)), G @ r

    best = None
    # two starts in damping: the model's, and twice it (a damping loop closed on the mode)
    for zscale in (1.0, 2.0):
        th = np.array(theta0)
        th[2 : 3 * m : 3] += math.log(zscale)
        th = np.array([np.clip(v, lo, hi) for v, (lo, hi) in zip(th, bounds, strict=True)])
        res = scipy.optimize.minimize(nll, th, jac=True, method="L-BFGS-B", bounds=bounds)
        if best is None or res.fun < best.fun:
            best = res
    assert best is not None  # internal: the loop ran
    theta = np.asarray(best.x, dtype=np.float64)
    _, G = _model(theta, f, f0, m)
    fisher = G @ G.T
    try:
        cov = np.linalg.inv(fisher)
        var = np.diag(cov)
    except np.linalg.LinAlgError:
        var = np.full(theta.size, np.nan)
    fn = f0 * np.exp(theta[1 : 3 * m : 3])
    zn = np.exp(theta[2 : 3 * m : 3])
    sf = fn * np.sqrt(np.maximum(var[1 : 3 * m : 3], 0.0))
    sz = zn * np.sqrt(np.maximum(var[2 : 3 * m : 3], 0.0))
    amp = np.exp(theta[0 : 3 * m : 3]) * p_mean
    return WhittleFit(fn, zn, sf, sz, amp, bool(best.success))


def modal_filter(
    shapes: list[FloatArray], i: int, order: list[int]
) -> tuple[FloatArray, list[int]]:
    """Weights that read mode ``i`` from the outputs and null the neighbours ``order``.

    ``shapes`` are real output shapes; the neighbours (nearest first) are nulled by the
    pseudo-inverse of ``[s_i, s_j ...]`` while it amplifies the outputs' noise by at most 3
    times the matched filter's (``|w| |s_i| <= 3``); further neighbours are left to the fit.
    """
    s_i = shapes[i]
    nrm = float(np.linalg.norm(s_i))
    p = s_i.size
    chosen = [j for j in order if j != i][: p - 1]
    while True:
        M = np.column_stack([s_i, *[shapes[j] for j in chosen]])
        w = np.linalg.pinv(M)[0]
        if not chosen or float(np.linalg.norm(w)) * nrm <= 3.0:
            return np.asarray(w, dtype=np.float64), chosen
        chosen = chosen[:-1]


def periodogram(x: FloatArray, fs: float) -> tuple[FloatArray, FloatArray]:
    """One-sided periodogram of ``x`` (linear trend removed, 20 % Tukey taper), and its bins."""
    n = x.size
    xd = scipy.signal.detrend(x)
    w = scipy.signal.windows.tukey(n, 0.2)
    X = np.fft.rfft(xd * w)
    P = (np.abs(X) ** 2 / (fs * float(np.sum(w * w)))).astype(np.float64)
    return P, np.fft.rfftfreq(n, 1.0 / fs).astype(np.float64)


def track_whittle(
    Y: FloatArray,
    fs: float,
    i: int,
    f_ref: FloatArray,
    z_ref: FloatArray,
    shapes: list[FloatArray],
    band: float,
) -> tuple[float, float, float, float, str, str]:
    """Fit mode ``i``'s modal coordinate, outputs only, over ``f0 / band^3 .. f0 band^3``.

    Returns ``(f, zeta, sigma f, sigma zeta, "whittle", reason)``, NaN with the reason
    when the window holds no estimate. ``shapes`` are the modes' real output shapes.

    The band is wide enough to hold about 80 % of the frequency information of a mode at
    Q 7 (:func:`band_information`); the model's other resonances in it are
    fitted too, and the nearest are nulled by the modal filter.
    """
    nan = math.nan
    f0 = float(f_ref[i])
    T = Y.shape[1] / fs
    if T * f0 < 20:
        why = f"the window holds {T * f0:.3g} periods of the mode; the fit needs 20"
        return nan, nan, nan, nan, "whittle", why
    fb = band**3
    lo_f, hi_f = f0 / fb, min(f0 * fb, 0.45 * fs)
    near = [
        j for j in range(f_ref.size) if (lo_f < f_ref[j] < hi_f and z_ref[j] < OVERDAMPED) or j == i
    ]
    near.sort(key=lambda j: abs(math.log(f_ref[j] / f0)))
    w, nulled = modal_filter(shapes, i, near)
    near = [j for j in near if j not in nulled]  # the target first: nearest to itself
    x = w @ (Y - Y.mean(axis=1, keepdims=True))
    P, f = periodogram(x, fs)
    sel = (f > lo_f) & (f < hi_f)
    if np.count_nonzero(sel) < 3 * len(near) + 8 or not np.any(P[sel] > 0):
        why = f"{np.count_nonzero(sel)} frequency bins in the fit band: too short a window"
        return nan, nan, nan, nan, "whittle", why
    fr = f_ref[near]
    fit = whittle_fit(P[sel], f[sel], f0, fr, np.maximum(z_ref[near], 1e-3), (fr / band, fr * band))
    fi, zi = float(fit.frequency_hz[0]), float(fit.damping_ratio[0])
    if not (f0 / band * 1.001 < fi < f0 * band / 1.001):
        why = "the fitted resonance ran to the edge of the search band (no peak near the model's)"
        return nan, nan, nan, nan, "whittle", why
    if zi < float(z_ref[i]) / 5:
        why = (
            f"the fitted damping ratio {zi:.2g} is a fifth of the model's or less: a narrow "
            "spike of the periodogram, not this mode (too weakly excited in this window)"
        )
        return nan, nan, nan, nan, "whittle", why
    if zi >= DAMPED:
        why = (
            f"the fitted damping ratio {zi:.2g} (Q {1 / (2 * zi):.2g}): too damped (by its "
            "loop or by nature) for its frequency to be tracked"
        )
        return nan, nan, nan, nan, "whittle", why
    peak = float(fit.amplitude[0]) / (2 * zi * fi * fi) ** 2
    floor = float(np.median(P[sel]))
    if peak < floor:
        why = (
            f"its peak stands {10 * math.log10(peak / floor):.1f} dB against the band's median: "
            "too weakly excited in this window"
        )
        return nan, nan, nan, nan, "whittle", why
    return fi, zi, float(fit.frequency_sigma_hz[0]), float(fit.damping_sigma[0]), "whittle", ""
