"""Export of a controller for the real-time system: state-space JSON and second-order sections.

Re-exported by :mod:`observer.lqg`. A change of rate maps the controller through the
bilinear (Tustin) transform both ways, ``s = 2 fs1 (z1 - 1) / (z1 + 1)`` and back at
``fs2`` (Franklin, Powell & Workman 1998, sec. 6.3.1, p. 191), so the response at ``fs2``
and frequency ``f`` equals the original's at the warped ``f1`` with
``fs1 tan(pi f1 / fs1) = fs2 tan(pi f / fs2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as la
import scipy.signal as sig

from . import _validation as check
from .errors import NumericalError
from .frequency import bode_matrix
from .types import FloatArray, StateSpaceModel

__all__ = [
    "ControllerSections",
    "controller_document",
    "controller_sections",
    "resample_controller",
]

#: Format tag of the controller document.
CONTROLLER_FORMAT = "modescope.controller/1"


def resample_controller(ctrl: StateSpaceModel, sample_rate_hz: float) -> StateSpaceModel:
    """Return the controller at another rate through the bilinear transform, both ways.

    Parameters
    ----------
    ctrl : StateSpaceModel
        Discrete controller.
    sample_rate_hz : float
        The new rate, Hz.

    Returns
    -------
    StateSpaceModel
        The same names; at its own rate when ``sample_rate_hz`` equals it.

    Raises
    ------
    NumericalError
        When the controller has a pole at ``z = -1`` (no bilinear preimage).
    """
    fs2 = check.positive_number("sample_rate_hz", sample_rate_hz, "a positive rate in Hz")
    if math.isclose(fs2, ctrl.sample_rate_hz, rel_tol=1e-12):
        return ctrl
    T = ctrl.dt_s
    n = ctrl.n_states
    X = 0.5 * (ctrl.A + np.eye(n))  # Ad = 2 X - I with X = (I - A T / 2)^-1
    try:
        Xi = la.inv(X)
    except la.LinAlgError:
        raise NumericalError("the controller has a pole at z = -1: no bilinear map") from None
    Ac = (2.0 / T) * (np.eye(n) - Xi)
    Bc = Xi @ ctrl.B / T
    Cc = ctrl.C @ Xi
    Dc = ctrl.D - 0.5 * ctrl.C @ Xi @ ctrl.B
    Ad, Bd, Cd, Dd, _ = sig.cont2discrete((Ac, Bc, Cc, Dc), 1.0 / fs2, method="bilinear")
    return StateSpaceModel(
        A=Ad,
        B=Bd,
        C=Cd,
        D=Dd,
        dt_s=1.0 / fs2,
        input_names=ctrl.input_names,
        output_names=ctrl.output_names,
        name=ctrl.name,
    )


def controller_document(
    ctrl: StateSpaceModel, sample_rate_hz: float | None = None
) -> dict[str, Any]:
    """Return the controller as a JSON-ready discrete state-space document.

    ``x[k+1] = A x[k] + B y[k]``, ``u[k] = C x[k] + D y[k]`` with ``y`` the sensors
    (``inputs``) and ``u`` the coil drives (``outputs``), the sign of the feedback
    included (the drives are added to the coils as they are).

    Parameters
    ----------
    ctrl : StateSpaceModel
        The controller (``LqgController.controller``).
    sample_rate_hz : float, optional
        Export at this rate (:func:`resample_controller`); default the controller's.

    Returns
    -------
    dict
        ``format`` (``modescope.controller/1``), ``name``, ``sample_rate_hz``, ``inputs``,
        ``outputs``, ``A``, ``B``, ``C``, ``D`` (lists of lists).
    """
    c = ctrl if sample_rate_hz is None else resample_controller(ctrl, sample_rate_hz)
    return {
        "format": CONTROLLER_FORMAT,
        "name": c.name,
        "sample_rate_hz": c.sample_rate_hz,
        "inputs": list(c.input_names),
        "outputs": list(c.output_names),
        "A": c.A.tolist(),
        "B": c.B.tolist(),
        "C": c.C.tolist(),
        "D": c.D.tolist(),
    }


@dataclass(frozen=True)
class ControllerSections:
    """The controller as one SOS cascade per coil/sensor pair.

    Attributes
    ----------
    sample_rate_hz : float
    inputs, outputs : tuple of str
        Sensor and coil names.
    sos : (n_outputs, n_inputs) tuple of (n_sections, 6) arrays
        ``sos[i][j]``: from sensor ``j`` to coil ``i``, rows ``[b0 b1 b2 1 a1 a2]`` in
        ``scipy.signal`` layout (``sosfilt``, ``sosfreqz``); the coil's drive is the sum
        over its sensors.
    """

    sample_rate_hz: float
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    sos: tuple[tuple[FloatArray, ...], ...]

    def to_document(self) -> dict[str, Any]:
        """Return the sections as JSON-ready values (one entry per pair)."""
        return {
            "format": "modescope.controller-sos/1",
            "sample_rate_hz": self.sample_rate_hz,
            "inputs": list(self.inputs),
            "outputs": list(self.outputs),
            "pairs": [
                {"output": o, "input": i, "sos": self.sos[a][b].tolist()}
                for a, o in enumerate(self.outputs)
                for b, i in enumerate(self.inputs)
            ],
        }


def _pair_sos(A: FloatArray, b: FloatArray, c: FloatArray, d: float, fs: float) -> FloatArray:
    """SOS of one SISO path: poles ``eig(A)``, zeros of the Rosenbrock pencil, gain matched."""
    n = A.shape[0]
    poles = la.eigvals(A)
    M = np.block([[A, b[:, None]], [c[None, :], np.array([[d]])]])
    N = np.zeros((n + 1, n + 1))
    N[:n, :n] = np.eye(n)
    zz = la.eigvals(M, N)
    zeros = zz[np.isfinite(zz) & (np.abs(zz) < 1e8)]
    zeros = _conjugate_clean(zeros)
    poles = _conjugate_clean(poles)
    delay = poles.size - zeros.size
    # gain: the path's own response against the unit-gain factorisation, where it is largest
    f = np.linspace(0.0, 0.45 * fs, 64)
    zf = np.exp(2j * np.pi * f / fs)
    h_ss = np.array([c @ np.linalg.solve(z * np.eye(n) - A, b) + d for z in zf])
    h_zp = np.array([np.prod(z - zeros) / np.prod(z - poles) for z in zf])
    k_ref = int(np.argmax(np.abs(h_ss)))
    if abs(h_ss[k_ref]) == 0.0:
        return np.array([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]])
    gain = float((h_ss[k_ref] / h_zp[k_ref]).real)
    # scipy-stubs types zpk2sos's roots as real; scipy takes (and pairs) complex ones
    sos = (
        sig.zpk2sos(zeros, poles, gain)  # type: ignore[arg-type]
        if poles.size
        else np.array([[gain, 0, 0, 1, 0, 0]])
    )
    # zpk2sos pads missing zeros at the origin (a factor z each); put the delay back
    for _ in range(delay):
        sos = np.vstack([sos, [0.0, 1.0, 0.0, 1.0, 0.0, 0.0]])
    return np.asarray(sos, dtype=np.float64)


def _conjugate_clean(r: np.ndarray) -> np.ndarray:
    """Make nearly-real roots real and pair the complex ones exactly (zpk2sos needs it)."""
    r = np.asarray(r, dtype=np.complex128)
    real = r[np.abs(r.imag) <= 1e-9 * np.maximum(1.0, np.abs(r))].real
    upper = r[r.imag > 1e-9 * np.maximum(1.0, np.abs(r))]
    return np.concatenate([real.astype(np.complex128), upper, upper.conj()])


def controller_sections(
    ctrl: StateSpaceModel, sample_rate_hz: float | None = None
) -> ControllerSections:
    """Second-order sections per coil/sensor pair, at a chosen rate.

    Parameters
    ----------
    ctrl : StateSpaceModel
        The controller (``LqgController.controller``).
    sample_rate_hz : float, optional
        Rate of the sections (:func:`resample_controller`); default the controller's.

    Returns
    -------
    ControllerSections

    Raises
    ------
    NumericalError
        When a pair's sections do not reproduce its state-space response (relative error
        above 1e-6 of the pair's peak on a 0-0.45 fs grid).
    """
    c = ctrl if sample_rate_hz is None else resample_controller(ctrl, sample_rate_hz)
    fs = c.sample_rate_hz
    f = np.linspace(0.0, 0.45 * fs, 200)
    H = bode_matrix(c, f)
    rows = []
    for i in range(c.n_outputs):
        row = []
        for j in range(c.n_inputs):
            sos = _pair_sos(c.A, c.B[:, j], c.C[i], float(c.D[i, j]), fs)
            _, h = sig.sosfreqz(sos, worN=f, fs=fs)
            scale = max(float(np.abs(H[i, j]).max()), 1e-300)
            err = float(np.abs(h - H[i, j]).max()) / scale
            if err > 1e-6:
                raise NumericalError(
                    f"the sections of {c.input_names[j]} -> {c.output_names[i]} miss the "
                    f"state-space response by {err:.2g} of its peak"
                )
            sos.setflags(write=False)
            row.append(sos)
        rows.append(tuple(row))
    return ControllerSections(fs, c.input_names, c.output_names, tuple(rows))
