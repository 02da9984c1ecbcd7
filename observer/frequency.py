"""Model frequency responses and measured transfer functions.

``bode_matrix`` evaluates ``G(z) = C (zI - A)^-1 B + D`` on the unit circle through the
complex Schur form ``A = Z T Z^H`` (Laub 1981, IEEE TAC 26, p. 407: a unitary reduction,
then one triangular-like solve per frequency), never by inverting ``zI - A``.
``transfer_function_estimate`` is the Welch H1 estimator with multiple coherence
(Bendat & Piersol 2010, Random Data, 4th ed., sec. 7.3, pp. 220-228).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
from numpy.typing import ArrayLike

from . import _validation as check
from .errors import DimensionError, NumericalError
from .modal import modal_form
from .types import ComplexArray, FloatArray, StateSpaceModel

__all__ = ["TransferFunctionEstimate", "bode_matrix", "transfer_function_estimate"]

_FREQ_CHUNK = 256


def _frf(
    A: FloatArray, B: FloatArray, C: FloatArray, D: FloatArray, z: ComplexArray
) -> ComplexArray:
    n = A.shape[0]
    p, m = D.shape
    out = np.empty((p, m, z.size), dtype=np.complex128)
    if n == 0:
        out[:] = D[:, :, None]
        return out
    T, Z = la.schur(A.astype(np.complex128), output="complex")
    Bt = Z.conj().T @ B
    Ct = C @ Z
    eye = np.eye(n)
    for s in range(0, z.size, _FREQ_CHUNK):
        zz = z[s : s + _FREQ_CHUNK]
        M = zz[:, None, None] * eye - T
        try:
            X = np.linalg.solve(M, np.broadcast_to(Bt, (zz.size, n, m)))
        except np.linalg.LinAlgError:
            raise NumericalError("a pole of the model lies on an evaluation frequency") from None
        out[:, :, s : s + zz.size] = np.moveaxis(Ct @ X + D, 0, -1)
    return out


def bode_matrix(
    model: StateSpaceModel, freq_hz: ArrayLike, *, modal_states: bool = False
) -> ComplexArray:
    """Frequency-response matrix of a discrete model.

    Parameters
    ----------
    model : StateSpaceModel
        Discrete model with sample period ``dt_s``.
    freq_hz : (n_freq,) array_like
        Frequencies in Hz (>= 0); the response is evaluated at ``z = exp(2 pi i f dt_s)``.
    modal_states : bool
        If False (default), the input-output response ``C (zI - A)^-1 B + D`` of shape
        ``(n_outputs, n_inputs, n_freq)``. If True, the paper's Fig. 6: the response from
        each excitation input to each **estimated modal state** of the steady-state
        observer ``x^[k+1] = (A - KC) x^[k] + (B - KD) u[k] + K y[k]`` when it is driven
        by that excitation and by the model's own (noise-free) output ``y = G(z) u``. In
        the modal coordinates of :func:`~observer.modal.modal_form` this transfer function
        is ``(zI - A + KC)^-1 (B - KD + K G(z))``, which equals ``(zI - Lambda)^-1 B_modal``
        exactly (the observer is unbiased), so it does not depend on ``K``; shape
        ``(n_states, n_inputs, n_freq)``, rows ordered as the modal states (two per
        complex mode, by frequency).

    Returns
    -------
    H : complex array
        ``(n_outputs, n_inputs, n_freq)``, or ``(n_states, n_inputs, n_freq)`` with
        ``modal_states``. Units: output (state) units per input unit.

    Raises
    ------
    DimensionError
        When ``freq_hz`` is not a 1-D array of finite non-negative frequencies.
    NumericalError
        When a pole lies exactly on an evaluation frequency, or the modal form fails.
    """
    f = check.frequencies_hz("freq_hz", freq_hz)
    z = np.exp(2j * np.pi * f * model.dt_s)
    if modal_states:
        mm = modal_form(model).model
        n = mm.n_states
        return _frf(mm.A, mm.B, np.eye(n), np.zeros((n, mm.n_inputs)), z)
    return _frf(model.A, model.B, model.C, model.D, z)


@dataclass(frozen=True)
class TransferFunctionEstimate:
    """Measured transfer-function matrix (Welch H1) with coherence.

    Attributes
    ----------
    freq_hz : (n_freq,) array
        Frequencies in Hz, ``0 .. fs/2``.
    H : (n_outputs, n_inputs, n_freq) complex array
        H1 estimate ``S_yu S_uu^-1``.
    coherence : (n_outputs, n_freq) array
        Multiple coherence of each output with all inputs, in ``[0, 1]`` (the ordinary
        coherence for one input).
    n_segments : int
        Number of averaged segments.
    """

    freq_hz: FloatArray
    H: ComplexArray
    coherence: FloatArray
    n_segments: int


def transfer_function_estimate(
    u: ArrayLike,
    y: ArrayLike,
    fs_hz: float,
    *,
    nperseg: int | None = None,
    noverlap: int | None = None,
) -> TransferFunctionEstimate:
    """Welch H1 estimate of a MIMO transfer-function matrix with multiple coherence.

    Parameters
    ----------
    u : (n_inputs, n_samples) array_like
        Input signals (1-D for one input).
    y : (n_outputs, n_samples) array_like
        Output signals (1-D for one output), same length as ``u``.
    fs_hz : float
        Sample rate in Hz.
    nperseg : int, optional
        Segment length; default the largest power of two not above ``n_samples / 8``
        (at least 16 segments with the default half overlap).
    noverlap : int, optional
        Overlap between segments; default ``nperseg // 2``.

    Returns
    -------
    TransferFunctionEstimate

    Notes
    -----
    Hann window, mean removed per segment. ``H(f) = S_yu(f) S_uu(f)^+`` (pseudo-inverse,
    so a frequency where the inputs carry no power gives zero rather than failing) and
    the multiple coherence ``gamma_p^2 = S_yu[p] S_uu^+ S_yu[p]^H / S_yy[p, p]``
    (Bendat & Piersol 2010, eqs. 7.35 and 7.42, pp. 224-226).

    Raises
    ------
    DimensionError
        Mismatched lengths, non-finite samples, a segment longer than the data, a
        non-positive sample rate.
    """
    U = check.signals("u", u)
    Y = check.signals("y", y, n_samples=U.shape[1])
    fs = check.positive_number("fs_hz", fs_hz, "a positive sample rate")
    N = U.shape[1]
    if nperseg is None:
        nperseg = max(8, 1 << max(0, int(np.floor(np.log2(max(N // 8, 1))))))
    nperseg = int(nperseg)
    if nperseg < 2 or nperseg > N:
        raise DimensionError(f"nperseg={nperseg} must be between 2 and the {N} samples")
    step = nperseg - (nperseg // 2 if noverlap is None else int(noverlap))
    if step < 1:
        raise DimensionError(f"noverlap={noverlap} must be smaller than nperseg={nperseg}")
    win = np.hanning(nperseg + 2)[1:-1]

    def spectra(X: FloatArray) -> ComplexArray:
        seg = np.lib.stride_tricks.sliding_window_view(X, nperseg, axis=-1)[:, ::step, :]
        seg = (seg - seg.mean(axis=-1, keepdims=True)) * win
        return np.fft.rfft(seg, axis=-1)

    Uf, Yf = spectra(U), spectra(Y)
    nseg = Uf.shape[1]
    Suu = np.einsum("isf,jsf->fij", Uf, Uf.conj()) / nseg
    Syu = np.einsum("psf,msf->fpm", Yf, Uf.conj()) / nseg
    Syy = np.einsum("psf,psf->fp", Yf, Yf.conj()).real / nseg
    Suu_pinv = np.linalg.pinv(Suu, rcond=1e-12, hermitian=True)
    H = Syu @ Suu_pinv
    num = np.einsum("fpm,fpm->fp", H, Syu.conj()).real
    with np.errstate(invalid="ignore", divide="ignore"):
        coh = np.where(Syy > 0, num / np.where(Syy > 0, Syy, 1.0), 0.0)
    coh = np.clip(coh, 0.0, 1.0)
    freq = np.fft.rfftfreq(nperseg, d=1.0 / fs)
    return TransferFunctionEstimate(
        freq_hz=np.asarray(freq, dtype=np.float64),
        H=np.ascontiguousarray(np.moveaxis(H, 0, -1)),
        coherence=np.ascontiguousarray(coh.T),
        n_segments=int(nseg),
    )
