"""Per-mode frequency and damping tracking over sliding windows, and drift statistics.

Each mode of a reference model is tracked on its own view of the data. With outputs only
(ambient data, the normal case in operation), the outputs are combined by a modal filter
(the mode's output shape, with the nearest neighbours' shapes nulled by a pseudo-inverse),
and the periodogram of that modal coordinate is fitted by maximum likelihood (Whittle
1953) over ``f0 / band^3 .. f0 band^3``: a damped resonance per model mode left in the
coordinate, a coloured forcing and a power-law background (:mod:`._whittle`). The fit is
asymptotically efficient: its scatter approaches the bound below.

When the window's inputs are known (``track_modes(..., u=...)``, the session's actuator
signals) and are an external drive, the output projected on the mode's shape is instead
fitted by an ARX model driven by them (Ljung 1999, *System Identification*, 2nd ed.,
sec. 4.2 and 7.3): the motion the drive explains is then known rather than noise, so the
estimate is limited by the ambient remainder only, and its sigma comes from the fit's
covariance. When the inputs are the corrections of closed loops (the present and past
outputs explain them, :func:`._poles.feedback_share`), they carry no information the
outputs lack and an ARX on them is biased (the noise goes round the loop; Ljung 1999, sec.
13.4): the outputs alone are fitted, and the resonance tracked is the one *as operated*
(the closed-loop pole). For the IP's velocity-damping loops its frequency is the open-loop
one within 1 % (the loops add damping, not stiffness), so a drift of the mechanics is a
drift of the tracked frequency one for one; its damping is the loops' (Q 7-9, not the
model's 11-30).

From ``T`` seconds of a mode of frequency ``f`` and damping ratio ``zeta`` driven by broad-band
noise, the frequency is known to about ``sigma_f / f = sqrt(zeta / (2 pi f T))`` and the
damping to about ``sigma_zeta / zeta = sqrt(1 / (2 pi f T zeta))`` (Gersch 1974, "On the
achievable accuracy of structural system parameter estimates", J. Sound Vib. 34, 63-79,
p. 70; the Cramer-Rao bound of the Whittle likelihood for one mode). These limits are what
:func:`track_modes` reports as uncertainty; drift thresholds are calibrated from the
estimates' observed spread over a reference period (:func:`calibrate`), which includes the
estimator's own excess. ``bench/tracking.py`` measures the scatter against the limit on
hold-out plants of the simulator's family, loops open and closed.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.signal
from numpy.typing import ArrayLike

from . import _validation as check
from ._poles import arx_poles, feedback_share, pole_sigma
from ._whittle import OVERDAMPED, track_whittle
from .errors import DimensionError
from .types import ComplexArray, FloatArray

__all__ = [
    "Calibration",
    "ModeEstimate",
    "calibrate",
    "damping_uncertainty",
    "drift_score",
    "frequency_uncertainty",
    "track_modes",
]


@dataclass(frozen=True)
class ModeEstimate:
    """One mode's tracked frequency and damping over one window.

    Attributes
    ----------
    index : int
        The reference mode's index.
    frequency_hz, damping_ratio : float
        The estimate; NaN when no pole could be matched.
    frequency_sigma_hz, damping_sigma : float
        One-sigma uncertainty of the output-only estimate: the broad-band-excitation
        limit ``sqrt(zeta / (2 pi f T))`` for the window length (Gersch 1974, p. 70).
    duration_s : float
        Window length the estimate comes from.
    method : str
        ``"arx"`` (the known inputs were used) or ``"whittle"`` (outputs only).
    fit_frequency_sigma_hz, fit_damping_sigma : float
        One-sigma uncertainty from the fit's own parameter covariance (``"arx"``: least
        squares, white equation errors; Ljung 1999, eq. 9.17, p. 284; ``"whittle"``: the
        inverse Whittle Fisher information, a little above the output-only limit since
        the fit band holds part of the information). With a known drive far above the
        ambient noise the ARX's is far below the output-only limit.
    reason : str
        Why there is no estimate (empty when there is one): the window is too short, the
        model calls the pair overdamped, the fitted peak left the search band or does
        not stand above the background, the fitted damping is no resonance's.
    """

    index: int
    frequency_hz: float
    damping_ratio: float
    frequency_sigma_hz: float
    damping_sigma: float
    duration_s: float
    method: str = "whittle"
    fit_frequency_sigma_hz: float = math.nan
    fit_damping_sigma: float = math.nan
    reason: str = ""

    @property
    def best_frequency_sigma_hz(self) -> float:
        """The fit's sigma when it has one, else the output-only limit."""
        s = self.fit_frequency_sigma_hz
        return s if math.isfinite(s) and s > 0 else self.frequency_sigma_hz

    @property
    def valid(self) -> bool:
        """True when a pole was matched."""
        return math.isfinite(self.frequency_hz) and math.isfinite(self.damping_ratio)


@dataclass(frozen=True)
class Calibration:
    """Centre and spread of a tracked quantity over a reference period.

    ``baseline`` is the median, ``spread`` a robust standard deviation (1.4826 MAD, never
    below ``floor``), ``n`` the number of estimates used.
    """

    baseline: float
    spread: float
    n: int


def frequency_uncertainty(frequency_hz: float, damping_ratio: float, duration_s: float) -> float:
    """Return the one-sigma frequency uncertainty ``f sqrt(zeta / (2 pi f T))`` in Hz."""
    f = float(frequency_hz)
    z = max(float(damping_ratio), 1e-6)
    if not (f > 0 and duration_s > 0):
        return math.nan
    return f * math.sqrt(z / (2 * math.pi * f * duration_s))


def damping_uncertainty(frequency_hz: float, damping_ratio: float, duration_s: float) -> float:
    """Return the one-sigma damping-ratio uncertainty ``zeta sqrt(1 / (2 pi f T zeta))``."""
    f = float(frequency_hz)
    z = max(float(damping_ratio), 1e-6)
    if not (f > 0 and duration_s > 0):
        return math.nan
    return z * math.sqrt(1.0 / (2 * math.pi * f * duration_s * z))


def _projection(shapes: ComplexArray | None, i: int, p: int) -> FloatArray:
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


def track_modes(
    y: ArrayLike,
    fs_hz: float,
    reference_hz: ArrayLike,
    reference_damping: ArrayLike,
    *,
    shapes: ArrayLike | None = None,
    extra_order: int = 4,
    oversample: float = 6.0,
    band: float = 1.15,
    only: Sequence[int] | None = None,
    u: ArrayLike | None = None,
) -> tuple[ModeEstimate, ...]:
    """Estimate each reference mode's frequency and damping from one window of outputs.

    Without inputs (``u`` None or all zero), or when the inputs are closed-loop
    corrections (explained by the outputs), the outputs alone are used: a Whittle
    maximum-likelihood fit of the mode's modal coordinate (``"whittle"``; the mode as
    operated). With an external drive as inputs, the outputs projected on the mode's shape
    are fitted by an ARX model driven by them (``"arx"``): the part of the motion the drive
    explains is then known, not noise, and only the ambient remainder limits the estimate.

    Parameters
    ----------
    y : (p, N) array
        Output samples of the window (``p`` channels).
    fs_hz : float
        Sample rate.
    reference_hz, reference_damping : (n_modes,) arrays
        The model's mode frequencies (Hz) and damping ratios; the search for each mode is
        centred there.
    shapes : (n_modes, p) complex array, optional
        Mode shapes at the outputs; the outputs are projected on each. Default: the sum.
    extra_order : int
        ARX only: orders beyond two per reference mode in the pass band, for the filters
        and unmodelled dynamics.
    oversample : float
        ARX only: decimate to about this many samples per period of the mode.
    band : float
        Each mode is searched in ``[f / band, f * band]``; the Whittle fit uses the
        periodogram over ``[f / band^3, f * band^3]``.
    only : sequence of int, optional
        Estimate only these modes (the others still compete for poles in the matching).
    u : (m, N) array, optional
        The window's inputs (same samples as ``y``).

    Returns
    -------
    tuple of ModeEstimate
        One per reference mode (or per entry of ``only``), in that order; NaN where
        nothing matched, with the ``reason``.

    Raises
    ------
    DimensionError
        On a wrong shape or non-finite samples.
    """
    Y, fs, f_ref, z_ref, S, Uk = _checked(y, fs_hz, reference_hz, reference_damping, shapes, u)
    T = Y.shape[1] / fs
    out = []
    wanted = range(f_ref.size) if only is None else [int(k) for k in only]
    for i in wanted:
        if not 0 <= i < f_ref.size:
            raise DimensionError(f"only names mode {i}, but there are {f_ref.size} modes")
        f0, z0 = float(f_ref[i]), float(z_ref[i])
        f, z, sf, sz, method, why = _track_one(
            Y, Uk, fs, i, f_ref, z_ref, S, extra_order, oversample, band
        )
        fz = z if math.isfinite(z) else float(z0)
        ff = f if math.isfinite(f) else float(f0)
        out.append(
            ModeEstimate(
                index=i,
                frequency_hz=f,
                damping_ratio=z,
                frequency_sigma_hz=frequency_uncertainty(ff, fz, T),
                damping_sigma=damping_uncertainty(ff, fz, T),
                duration_s=T,
                method=method,
                fit_frequency_sigma_hz=sf,
                fit_damping_sigma=sz,
                reason=why,
            )
        )
    return tuple(out)


def _checked(
    y: ArrayLike,
    fs_hz: float,
    reference_hz: ArrayLike,
    reference_damping: ArrayLike,
    shapes: ArrayLike | None,
    u: ArrayLike | None,
) -> tuple[FloatArray, float, FloatArray, FloatArray, ComplexArray | None, FloatArray | None]:
    """Check the inputs of :func:`track_modes`; return them with ``u`` without silent channels."""
    Y = check.signals("y", y, flat_ok=False)
    f_ref = np.atleast_1d(np.asarray(reference_hz, dtype=np.float64))
    z_ref = np.atleast_1d(np.asarray(reference_damping, dtype=np.float64))
    if f_ref.shape != z_ref.shape:
        raise DimensionError(f"reference_damping has shape {z_ref.shape}, expected {f_ref.shape}")
    S = None if shapes is None else np.asarray(shapes, dtype=np.complex128)
    if S is not None and S.shape != (f_ref.size, Y.shape[0]):
        raise DimensionError(f"shapes has shape {S.shape}, expected {(f_ref.size, Y.shape[0])}")
    Uk: FloatArray | None = None
    if u is not None:
        Uk = check.signals("u", u, n_samples=Y.shape[1], flat_ok=False)
        Uk = Uk[np.std(Uk, axis=1) > 0]
        if Uk.shape[0] == 0:
            Uk = None
    fs = check.positive_number("fs_hz", fs_hz, "a positive sample rate")
    return Y, fs, f_ref, z_ref, S, Uk


def _track_one(
    Y: FloatArray,
    U: FloatArray | None,
    fs: float,
    i: int,
    f_ref: FloatArray,
    z_ref: FloatArray,
    S: ComplexArray | None,
    extra_order: int,
    oversample: float,
    band: float,
) -> tuple[float, float, float, float, str, str]:
    """Return ``(f, zeta, fit sigma f, fit sigma zeta, method, reason)`` for mode ``i``."""
    f0 = float(f_ref[i])
    if not (0 < f0 < 0.45 * fs):
        why = f"its frequency {f0:.4g} Hz is outside the window's band (0, {0.45 * fs:.4g}) Hz"
        return math.nan, math.nan, math.nan, math.nan, "whittle", why
    if float(z_ref[i]) >= OVERDAMPED:
        why = f"the model's damping ratio {float(z_ref[i]):.2g} is an overdamped pair"
        return math.nan, math.nan, math.nan, math.nan, "whittle", why
    if U is not None:
        arx = _track_arx(Y, U, fs, i, f_ref, z_ref, S, extra_order, oversample, band)
        if arx is not None:
            return arx
    return track_whittle(Y, fs, i, f_ref, z_ref, _real_shapes(S, f_ref.size, Y.shape[0]), band)


def _real_shapes(S: ComplexArray | None, n: int, p: int) -> list[FloatArray]:
    return [_projection(S, k, p) if S is not None else np.ones(p) / math.sqrt(p) for k in range(n)]


def _track_arx(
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
) -> tuple[float, float, float, float, str, str] | None:
    """Known drives: ARX fit of the shape-projected output; None when ``U`` is feedback.

    Corrections of a closed loop are a causal function of the outputs (their noise goes
    round the loop): an ARX on them is biased (Ljung 1999, sec. 13.4), so when the
    window's inputs are explained by the outputs (:func:`._poles.feedback_share` over 1/2)
    the caller fits the outputs alone.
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
        return None  # too short a window for the filters and the fit: outputs only
    YU = np.vstack([Y, U])
    # the same zero-phase filter on inputs and outputs leaves their relation unchanged
    XUf = _sosfiltfilt(sos, YU - YU.mean(axis=1, keepdims=True))[:, ::q]
    Xf, Uf = XUf[:p], XUf[p:]
    if feedback_share(Uf, Xf) > 0.5:
        return None
    x = _projection(S, i, p) @ Xf if S is not None else Xf.sum(axis=0)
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


def calibrate(values: Sequence[float] | ArrayLike, *, floor: float = 0.0) -> Calibration:
    """Return the median and robust spread of ``values`` (NaN entries are ignored)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return Calibration(math.nan, math.nan, 0)
    med = float(np.median(v))
    mad = float(np.median(np.abs(v - med))) * 1.4826
    return Calibration(med, max(mad, float(floor)), int(v.size))


def drift_score(value: float, calibration: Calibration) -> float:
    """Return ``(value - baseline) / spread``: the drift in units of the reference spread."""
    if not (calibration.spread > 0) or not math.isfinite(value):
        return math.nan
    return (float(value) - calibration.baseline) / calibration.spread
