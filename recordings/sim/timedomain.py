"""Time-domain simulation: a modal recursion per eigenvalue, the drives and the ground.

The discrete state matrix is diagonalised once (cached) and each eigenvalue runs one
first-order ``lfilter``; time-varying sessions run piece by piece, carrying the state
exactly across the pieces.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as la
import scipy.signal as sig

from observer import ComplexArray, FloatArray

from ..errors import RecordingError
from .plant import Plant

__all__ = [
    "accelerometer_noise",
    "accelerometer_readout",
    "band_noise",
    "ground_motion",
    "mm",
    "n_samples",
    "run_modal",
]


_EIG_CACHE: dict[int, tuple[FloatArray, ComplexArray, ComplexArray, ComplexArray]] = {}


def _eig(A_d: FloatArray) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
    hit = _EIG_CACHE.get(id(A_d))
    if hit is not None and hit[0] is A_d:
        return hit[1], hit[2], hit[3]
    lam, V = la.eig(A_d)
    Vi = la.inv(V)
    if len(_EIG_CACHE) > 64:
        _EIG_CACHE.clear()
    _EIG_CACHE[id(A_d)] = (A_d, lam, V, Vi)
    return lam, V, Vi


def mm(a: FloatArray, b: FloatArray) -> FloatArray:
    """Return ``a @ b`` for a small ``a`` and a long ``b`` without BLAS threads.

    On a shared, loaded machine a threaded BLAS spends most of its time contending for
    cores on these thin products (20 s against 1.2 s single-threaded for a 2 h session);
    numpy's own einsum loop is single-threaded and steady.
    """
    out: FloatArray = np.einsum("ij,jk->ik", a, b)
    return out


def run_modal(A_d: FloatArray, Bu: FloatArray, x0: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Simulate ``x[k+1] = A_d x[k] + w[k]`` for input ``Bu = B u`` of shape (n, N).

    Returns (x (n, N), x at N). One first-order recursion per eigenvalue of ``A_d``
    (``z[k] = lam z[k-1] + w[k-1]``, ``z[0] = z0``), as the shared bench's simulator does.
    """
    lam, V, Vi = _eig(A_d)
    # real products: numpy's complex-times-real matmul does not use BLAS
    W = mm(Vi.real, Bu) + 1j * mm(Vi.imag, Bu)
    z0 = Vi @ x0
    # v = [z0, w[0], ..., w[N-2]] through 1 / (1 - lam q^-1) gives z[0..N-1]
    v = np.empty_like(W)
    v[:, 0] = z0
    v[:, 1:] = W[:, :-1]
    Z = np.empty_like(W)
    for i in range(lam.size):
        Z[i] = sig.lfilter([1.0], [1.0, -lam[i]], v[i])
    z_end = lam * Z[:, -1] + W[:, -1]
    X = mm(V.real, np.ascontiguousarray(Z.real)) - mm(V.imag, np.ascontiguousarray(Z.imag))
    return np.asarray(X, dtype=np.float64), np.asarray((V @ z_end).real, dtype=np.float64)


def band_noise(
    rng: np.random.Generator, n: int, fs: float, band_hz: tuple[float, float]
) -> FloatArray:
    """Return unit-RMS white noise through a 4th-order Butterworth band-pass ``band_hz``."""
    sos = sig.butter(4, band_hz, btype="bandpass", fs=fs, output="sos")
    pad = int(40 * fs / band_hz[0]) if band_hz[0] > 0 else 0
    pad = min(pad, 20000)
    u = sig.sosfilt(sos, rng.standard_normal(n + pad))[pad:]
    return np.asarray(u / u.std(), dtype=np.float64)


def ground_motion(rng: np.random.Generator, n: int, plant: Plant) -> FloatArray:
    """Return the ground displacement (3, n): microseismic peak in x, z; a little yaw."""
    fs = plant.sample_rate_hz
    f0 = plant.params.ground_microseism_hz
    sos = sig.butter(2, (0.6 * f0, 1.6 * f0), btype="bandpass", fs=fs, output="sos")
    low = sig.butter(2, 0.05, btype="lowpass", fs=fs, output="sos")
    pad = 4000
    out = np.empty((3, n))
    levels = (
        plant.params.ground_microseism_m,
        plant.params.ground_microseism_m,
        plant.params.ground_yaw_rad,
    )
    for i, level in enumerate(levels):
        white = rng.standard_normal(n + pad)
        peak = sig.sosfilt(sos, white)[pad:]
        drift = sig.sosfilt(low, rng.standard_normal(n + pad))[pad:]
        g = peak / peak.std() + 0.3 * drift / drift.std()
        out[i] = level * g / g.std()
    return out


def accelerometer_noise(rng: np.random.Generator, n: int, plant: Plant) -> FloatArray:
    """Return the accelerometers' noise (3, n): a white floor and a ``1/f`` rise below it.

    The amplitude spectral density is ``a0`` (``plant.acc_noise_asd``) above the corner
    ``f_c`` and ``a0 f_c / f`` below it, down to 1 mHz (a first-order low-pass on white
    noise, started in its stationary state): the tilt and thermal drift of real
    accelerometers at the IP's frequencies.

    Parameters
    ----------
    rng : numpy.random.Generator
    n : int
    plant : Plant

    Returns
    -------
    (3, n) array
    """
    fs = plant.sample_rate_hz
    f_c = plant.params.acc_noise_corner_hz
    f_p = min(1e-3, f_c / 10)
    a = float(np.exp(-2 * np.pi * f_p / fs))
    sigma = plant.acc_noise_asd[:, None] * np.sqrt(fs / 2)  # white at ASD a0
    white = sigma * rng.standard_normal((3, n))
    sigma_d = sigma * (f_c / f_p)  # the low-pass's gain is f_p / f above f_p
    drive = sigma_d * rng.standard_normal((3, n))
    # start in the stationary state: var = (1 - a) sigma_d^2 / (1 + a)
    y_prev = sigma_d * np.sqrt((1 - a) / (1 + a)) * rng.standard_normal((3, 1))
    red = sig.lfilter([1 - a], [1.0, -a], drive, axis=1, zi=a * y_prev)[0]
    return np.asarray(white + red, dtype=np.float64)


def accelerometer_readout(plant: Plant, x: FloatArray, u: FloatArray, g: FloatArray) -> FloatArray:
    """Return the accelerometers' readouts (3, N) before noise, tilt coupling included.

    ``C_acc x + D_acc u + G_acc g``: the ring's inertial acceleration at each sample for
    the held drive ``u`` and ground ``g``, plus ``g`` times the ring's tilt.
    """
    return mm(plant.C_acc, x) + mm(plant.D_acc, u) + mm(plant.G_acc, g)


def n_samples(duration_s: float, fs: float) -> int:
    """Return the samples in ``duration_s`` at ``fs``: at least two, or a clear error."""
    n = round(float(duration_s) * fs)
    if n < 2:
        raise RecordingError(f"duration_s must cover at least two samples, got {duration_s}")
    return n
