"""Frequency-domain output-error fit of the refinement: DFT bins, regressors, weights.

The DFT of a finite record of ``y = G(z) u`` is ``G U + T`` with ``T`` rational with the
same poles (Pintelon & Schoukens 2012, sec. 6.3, pp. 176-180): per-segment transient
columns make the fit exact. Weights per bin approximate the maximum-likelihood estimator
for coloured disturbances (Pintelon & Schoukens 2012, sec. 9.6, pp. 283-290).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ._modal_regression import (
    _active_cols,
    _Block,
    _Fit,
    _lam,
    _Layout,
    _layout,
    _live_inputs,
    _Poles,
    _project,
    _ri,
)
from .types import ComplexArray, FloatArray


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


def _weights(sp: list[_Spectra], poles: _Poles, dt: float, flat: bool = False) -> list[FloatArray]:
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
        # a thousandth of the record's bins (0.05 Hz for 1800 s): in samples, not Hz
        n_samples = x.duration_s / dt
        width = int(max(5, min(max(n // 4, 1), round(1e-3 * n_samples))))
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
