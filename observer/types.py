"""Frozen value types shared by the observer package.

A model is always discrete time, in predictor (innovation) form
(Van Overschee & De Moor 1996, eq. 4.3, p. 76)::

    x[k+1] = A x[k] + B u[k] + K e[k]
    y[k]   = C x[k] + D u[k] + e[k],      cov(e) = noise_covariance

with sample period ``dt_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _validation as check
from .errors import DimensionError

__all__ = [
    "BoolArray",
    "ComplexArray",
    "FloatArray",
    "IntArray",
    "KalmanGains",
    "ModalModel",
    "Mode",
    "ObserverOutput",
    "StateSpaceModel",
]

#: The array aliases of the three packages (observer, recordings, server), defined here only.
FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class StateSpaceModel:
    """Discrete-time state-space model in innovation form.

    Parameters
    ----------
    A : (n, n) array
        State matrix.
    B : (n, m) array
        Input matrix.
    C : (p, n) array
        Output matrix.
    D : (p, m) array
        Feed-through matrix.
    dt_s : float
        Sample period in seconds.
    K : (n, p) array or None
        Innovation-form (predictor) Kalman gain.
    noise_covariance : (p, p) array or None
        Covariance of the innovation ``e``.
    input_names, output_names : tuple of str
        Signal names (``xCorr``, ``xLvdt``); default ``u0..``, ``y0..``.
    name : str
        Free text.

    Raises
    ------
    DimensionError
        When any matrix has the wrong shape or a non-finite entry.
    """

    A: FloatArray
    B: FloatArray
    C: FloatArray
    D: FloatArray
    dt_s: float
    K: FloatArray | None = None
    noise_covariance: FloatArray | None = None
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    name: str = ""
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        A = check.square("A", self.A)
        n = A.shape[0]
        B = check.matrix("B", self.B, (n, None))
        m = B.shape[1]
        C = check.matrix("C", self.C, (None, n))
        p = C.shape[0]
        D = check.matrix("D", self.D, (p, m))
        set_ = object.__setattr__
        set_(self, "A", A)
        set_(self, "B", B)
        set_(self, "C", C)
        set_(self, "D", D)
        if self.K is not None:
            set_(self, "K", check.matrix("K", self.K, (n, p)))
        if self.noise_covariance is not None:
            R = check.matrix("noise_covariance", self.noise_covariance, (p, p))
            check.symmetric("noise_covariance", R)
            set_(self, "noise_covariance", R)
        set_(self, "dt_s", check.positive_number("dt_s", self.dt_s, "a positive number of seconds"))
        ins = tuple(self.input_names) or tuple(f"u{i}" for i in range(m))
        outs = tuple(self.output_names) or tuple(f"y{i}" for i in range(p))
        if len(ins) != m:
            raise DimensionError(f"input_names has {len(ins)} names, B has {m} columns")
        if len(outs) != p:
            raise DimensionError(f"output_names has {len(outs)} names, C has {p} rows")
        set_(self, "input_names", ins)
        set_(self, "output_names", outs)

    @property
    def n_states(self) -> int:
        """Model order ``n``."""
        return int(self.A.shape[0])

    @property
    def n_inputs(self) -> int:
        """Number of inputs ``m``."""
        return int(self.B.shape[1])

    @property
    def n_outputs(self) -> int:
        """Number of outputs ``p``."""
        return int(self.C.shape[0])

    @property
    def sample_rate_hz(self) -> float:
        """``1 / dt_s``."""
        return 1.0 / self.dt_s

    def similarity(self, T: ArrayLike) -> StateSpaceModel:
        """Return the same system in new coordinates ``x = T z``.

        ``A' = T^-1 A T``, ``B' = T^-1 B``, ``C' = C T``, ``K' = T^-1 K``; D and the
        noise covariance are unchanged, so every input-output property is kept.
        """
        Tm = check.matrix("T", T, (self.n_states, self.n_states))
        try:
            Ti = np.linalg.inv(Tm)
        except np.linalg.LinAlgError:
            raise DimensionError("T is singular: not a similarity transform") from None
        return StateSpaceModel(
            A=Ti @ self.A @ Tm,
            B=Ti @ self.B,
            C=self.C @ Tm,
            D=self.D,
            dt_s=self.dt_s,
            K=None if self.K is None else Ti @ self.K,
            noise_covariance=self.noise_covariance,
            input_names=self.input_names,
            output_names=self.output_names,
            name=self.name,
            metadata=dict(self.metadata),
        )


@dataclass(frozen=True)
class Mode:
    """One mode of a model: a complex pole pair (or one real pole).

    Attributes
    ----------
    index : int
        Position in the mode table, sorted by frequency.
    frequency_hz : float
        Undamped natural frequency ``|s| / 2 pi`` of the continuous pole ``s = ln(z) / dt``.
    damping_ratio : float
        ``-Re(s) / |s|``.
    pole : complex
        Discrete pole ``z`` (upper half plane for a pair).
    states : tuple of int
        The modal-form state indices of this mode (two for a pair, one for a real pole).
    shape : (p,) complex array
        The mode's shape at the outputs (columns of ``C`` in modal form, as a complex vector).
    """

    index: int
    frequency_hz: float
    damping_ratio: float
    pole: complex
    states: tuple[int, ...]
    shape: ComplexArray

    @property
    def is_real(self) -> bool:
        """True for a real pole (a 1x1 block)."""
        return len(self.states) == 1


@dataclass(frozen=True)
class ModalModel:
    """A model in real modal canonical form and how it was obtained.

    Attributes
    ----------
    model : StateSpaceModel
        Block-diagonal ``A`` with 1x1 blocks and ``[[s, w], [-w, s]]`` blocks.
    T : (n, n) array
        Transformation from modal to original coordinates, ``x_original = T x_modal``.
    modes : tuple of Mode
        The mode table, sorted by frequency.
    """

    model: StateSpaceModel
    T: FloatArray
    modes: tuple[Mode, ...]


@dataclass(frozen=True)
class KalmanGains:
    """Steady-state Kalman gains of a model.

    Attributes
    ----------
    predictor_gain : (n, p) array
        ``K`` of the innovation form, ``x^[k+1|k] = A x^[k|k-1] + B u + K e``.
    filter_gain : (n, p) array
        ``L`` with ``x^[k|k] = x^[k|k-1] + L e[k]``, ``L = P C^T S^-1``.
    predicted_covariance : (n, n) array
        ``P``, the covariance of ``x - x^[k|k-1]`` (the DARE solution).
    filtered_covariance : (n, n) array
        Covariance of ``x - x^[k|k]``, ``P - L S L^T``.
    innovation_covariance : (p, p) array
        ``S = C P C^T + R``, the covariance of ``e``; normalises the NIS.
    source : str
        ``"model"`` (the model's identified ``K`` and innovation covariance) or ``"dare"``.
    dare_residual : float
        Largest DARE residual relative to the scale of ``P`` and ``Q`` (0 for ``"model"``).
    observer_spectral_radius : float
        ``max |eig(A - K C)|``, below 1.
    """

    predictor_gain: FloatArray
    filter_gain: FloatArray
    predicted_covariance: FloatArray
    filtered_covariance: FloatArray
    innovation_covariance: FloatArray
    source: str
    dare_residual: float
    observer_spectral_radius: float


@dataclass(frozen=True)
class ObserverOutput:
    """What the observer produces for a stretch of samples.

    Attributes
    ----------
    states : (n, N) array
        One-step predictions ``x^[k|k-1]`` of every state, in the model's coordinates.
    outputs : (p, N) array
        Output estimates ``y^[k] = C x^[k] + D u[k]``.
    innovations : (p, N) array
        ``e[k] = y[k] - y^[k]``.
    nis : (N,) array
        Normalised innovation squared ``e^T S^-1 e`` (chi-square with ``p`` degrees of
        freedom when the model is right).
    final_state : (n,) array
        ``x^[N]``, the prediction for the sample after the last one.

    Notes
    -----
    ``states`` and ``outputs`` are transposed views of one sample-major ``(N, n + p)``
    buffer (the layout the lifted GEMMs write without a transposing copy; use
    ``np.ascontiguousarray`` where row-contiguous memory matters); ``innovations`` is
    C-contiguous.
    """

    states: FloatArray
    outputs: FloatArray
    innovations: FloatArray
    nis: FloatArray
    final_state: FloatArray
