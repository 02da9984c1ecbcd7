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

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from . import _validation as check
from ._track_arx import real_shapes, track_arx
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
    path: str = ""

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
    Y, fs, f_ref, z_ref, S, Uk, note = _checked(
        y, fs_hz, reference_hz, reference_damping, shapes, u
    )
    T = Y.shape[1] / fs
    out = []
    wanted = range(f_ref.size) if only is None else [int(k) for k in only]
    for i in wanted:
        if not 0 <= i < f_ref.size:
            raise DimensionError(f"only names mode {i}, but there are {f_ref.size} modes")
        f0, z0 = float(f_ref[i]), float(z_ref[i])
        f, z, sf, sz, method, why, path = _track_one(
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
                path=path or (note if method == "whittle" else ""),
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
) -> tuple[FloatArray, float, FloatArray, FloatArray, ComplexArray | None, FloatArray | None, str]:
    """Check the inputs of :func:`track_modes`; return them with ``u`` without silent channels.

    The last item says why the outputs alone will serve when ``u`` gives no drive.
    """
    Y = check.signals("y", y, flat_ok=False)
    f_ref = np.atleast_1d(np.asarray(reference_hz, dtype=np.float64))
    z_ref = np.atleast_1d(np.asarray(reference_damping, dtype=np.float64))
    if f_ref.shape != z_ref.shape:
        raise DimensionError(f"reference_damping has shape {z_ref.shape}, expected {f_ref.shape}")
    S = None if shapes is None else np.asarray(shapes, dtype=np.complex128)
    if S is not None and S.shape != (f_ref.size, Y.shape[0]):
        raise DimensionError(f"shapes has shape {S.shape}, expected {(f_ref.size, Y.shape[0])}")
    Uk: FloatArray | None = None
    note = "no coil signals: the outputs alone"
    if u is not None:
        Uk = check.signals("u", u, n_samples=Y.shape[1], flat_ok=False)
        # constant to rounding (a stuck driver read through the session's decimating
        # filters wobbles by 1e-16 of its offset): no drive
        Uk = Uk[np.std(Uk, axis=1) > 1e-9 * np.max(np.abs(Uk), axis=1)]
        if Uk.shape[0] == 0:
            Uk, note = None, "the coil signals are constant over the window: the outputs alone"
    fs = check.positive_number("fs_hz", fs_hz, "a positive sample rate")
    return Y, fs, f_ref, z_ref, S, Uk, note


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
) -> tuple[float, float, float, float, str, str, str]:
    """Return ``(f, zeta, fit sigma f, fit sigma zeta, method, reason, path)`` for mode ``i``.

    ``path`` says why the outputs alone were fitted although drives were given (empty
    otherwise, and when none were given: the caller says so).
    """
    f0 = float(f_ref[i])
    nan = math.nan
    if not (0 < f0 < 0.45 * fs):
        why = f"its frequency {f0:.4g} Hz is outside the window's band (0, {0.45 * fs:.4g}) Hz"
        return nan, nan, nan, nan, "whittle", why, ""
    if float(z_ref[i]) >= OVERDAMPED:
        why = f"the model's damping ratio {float(z_ref[i]):.2g} is an overdamped pair"
        return nan, nan, nan, nan, "whittle", why, ""
    path = ""
    if U is not None:
        arx = track_arx(Y, U, fs, i, f_ref, z_ref, S, extra_order, oversample, band)
        if not isinstance(arx, str):
            return (*arx, "")
        path = arx
    shapes = real_shapes(S, f_ref.size, Y.shape[0])
    return (*track_whittle(Y, fs, i, f_ref, z_ref, shapes, band), path)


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
