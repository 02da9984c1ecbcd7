"""The mode tracker's input-output path: an ARX fit of a mode's response to known drives.

Private to :mod:`observer.tracking`. The output projected on the mode's shape and the
drives are band-limited by the same zero-phase filter (which leaves their relation
unchanged) and decimated to about ``oversample`` samples per period; an ARX model gives
the poles (Ljung 1999, *System Identification*, 2nd ed., sec. 4.2 and 7.3), which are
matched one-to-one to the reference modes near the mode
(``scipy.optimize.linear_sum_assignment``), and their sigma comes from the fit's
covariance (:func:`._poles.pole_sigma`).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import scipy.optimize
import scipy.signal

from ._poles import arx_poles, feedback_share, pole_sigma
from .types import ComplexArray, FloatArray

__all__ = ["projection", "real_shapes", "track_arx"]


def projection(shapes: ComplexArray | None, i: int, p: int) -> FloatArray:
    if shapes is None:
        w = np.ones(p)
    else:
        s = np.asarray(shapes[i], dtype=np.complex128)
        k = int(np.argmax(np.abs(s)))
        w = (s * np.exp(-1j * np.angle(s[k]))).real if np.abs(s[k]) > 0 else np.ones(p)
    nrm = float(np.linalg.norm(w))
    return w / nrm if nrm > 0 else np.ones(p) / math.sqrt(p)


@functools.lru_cache(maxsize=256)
def _filters(fs: float, f_lp: float, f_hp: float) -> FloatArray:
    """Low-pass (order 8) and high-pass (order 2) Butterworth sections, designed once.

    The cached array is shared by every later call, so it is read-only; scipy's
    ``sosfilt`` (a Cython memoryview) refuses read-only sections with "buffer source array
    is read-only", so callers hand it a copy (:func:`_sosfiltfilt`).
    """
    sos = np.vstack(
        [
            scipy.signal.butter(8, f_lp, btype="lowpass", fs=fs, output="sos"),
            scipy.signal.butter(2, f_hp, btype="highpass", fs=fs, output="sos"),
        ]
    )
    sos.setflags(write=False)
    return sos


def _sosfiltfilt(sos: FloatArray, x: FloatArray) -> FloatArray:
    """Zero-phase filtering along axis 1 that accepts read-only sections and samples."""
    return np.asarray(scipy.signal.sosfiltfilt(np.array(sos), x, axis=1), dtype=np.float64)


def real_shapes(S: ComplexArray | None, n: int, p: int) -> list[FloatArray]:
    return [projection(S, k, p) if S is not None else np.ones(p) / math.sqrt(p) for k in range(n)]


def track_arx(
    Y: FloatArray,
    U: FloatArray,
    fs: float,
    i: int,
    f_ref: FloatArray,
    z_ref: FloatArray,
    S: ComplexArray | None,
    extra_order: int,
    oversample: float,
    band: float,
) -> tuple[float, float, float, float, str, str] | str:
    """Known drives: ARX fit of the shape-projected output, or why the outputs alone serve.

    Corrections of a closed loop are a causal function of the outputs (their noise goes
    round the loop): an ARX on them is biased (Ljung 1999, sec. 13.4), so when the
    window's inputs are explained by the outputs (:func:`._poles.feedback_share` over 1/2)
    the caller fits the outputs alone; the returned string says why it does.
    """
    f0 = float(f_ref[i])
    nan = (math.nan, math.nan, math.nan, math.nan, "arx")
    q = max(1, int(fs / (oversample * f0)))
    fs_d = fs / q
    lo, hi = f0 / band, min(f0 * band, 0.45 * fs_d)
    f_lp = 0.4 * fs_d
    sos = _filters(fs, f_lp, f0 / 4)
    n_in = int(np.count_nonzero((f_ref > f0 / 4) & (f_ref < f_lp)))
    n_arx = 2 * max(1, n_in) + extra_order
    p = Y.shape[0]
    if not lo < hi or Y.shape[1] <= 3 * (2 * sos.shape[0] + 1) or Y.shape[1] // q <= 20 * n_arx:
        return "the window is too short for the input-output fit, so the outputs alone"
    YU = np.vstack([Y, U])
    # the same zero-phase filter on inputs and outputs leaves their relation unchanged
    XUf = _sosfiltfilt(sos, YU - YU.mean(axis=1, keepdims=True))[:, ::q]
    Xf, Uf = XUf[:p], XUf[p:]
    share = feedback_share(Uf, Xf)
    if share > 0.5:
        return (
            f"the coil signals are the loops' corrections (the outputs' present and past "
            f"explain {100 * share:.0f} % of them), so the outputs alone: the mode as operated"
        )
    x = projection(S, i, p) @ Xf if S is not None else Xf.sum(axis=0)
    poles, cov_a, a = arx_poles(x, Uf, n_arx)
    poles = poles[(poles.imag > 1e-9) & (np.abs(poles) < 1.0) & (np.abs(poles) > 0)]
    if poles.size == 0:
        return (*nan, "the ARX fit has no stable resonant pole")
    s = np.log(poles) * fs_d
    fc = np.abs(s) / (2 * np.pi)
    zc = -s.real / np.abs(s)
    # poles and reference modes compete over a band twice as wide as the search band: a
    # neighbour drifting just out of the search band (the IP-z pole below IP-x's band
    # after a temperature rise) must still claim its own pole, not leave it to this mode
    lo_w, hi_w = f0 / band**2, min(f0 * band**2, 0.45 * fs_d)
    keep = (fc > lo_w) & (fc < hi_w) & (zc > 0) & (zc < 0.5)
    fc, zc, poles = fc[keep], zc[keep], poles[keep]
    none = (*nan, "no pole of the ARX fit near the model's frequency")
    if fc.size == 0:
        return none
    in_band = np.flatnonzero((f_ref > lo_w) & (f_ref < hi_w))
    if i not in in_band:
        in_band = np.append(in_band, i)
    # cost: log-frequency distance in units of the band's width, plus a damping term
    cost = np.abs(np.log(fc[None, :] / f_ref[in_band, None])) / math.log(band)
    cost = cost + 0.1 * np.abs(np.log(zc[None, :] / np.maximum(z_ref[in_band, None], 1e-4)))
    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    for r, c in zip(rows, cols, strict=True):
        if in_band[r] == i:
            if not lo < fc[c] < hi:
                return none
            sf, sz = pole_sigma(complex(poles[c]), a, cov_a, fs_d)
            return float(fc[c]), float(zc[c]), sf, sz, "arx", ""
    return none
