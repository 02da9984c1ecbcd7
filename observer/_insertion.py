"""Missed-mode insertion of the refinement.

Peaks of input-residual coherence mark modes the subspace step missed; they replace the
pairs (or two real poles) whose removal costs least, kept when Akaike's criterion agrees.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal as sig
from numpy.typing import NDArray

from ._frequency_fit import _fproject, _Spectra
from ._modal_regression import (
    _group_rise,
    _lam,
    _Layout,
    _layout,
    _live_inputs,
    _mode_columns,
    _Poles,
    _ri,
)
from .types import ComplexArray, FloatArray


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
