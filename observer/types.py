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

from .errors import DimensionError

__all__ = ["FloatArray", "ModalModel", "Mode", "StateSpaceModel", "as_matrix"]

FloatArray = NDArray[np.float64]


def as_matrix(name: str, value: ArrayLike, shape: tuple[int | None, int | None]) -> FloatArray:
    """Validate one matrix at a public boundary and return a read-only float64 copy.

    Parameters
    ----------
    name : str
        The matrix's name, used in the error message.
    value : array_like
        The matrix. A 1-D array is refused: the caller must say which way it points.
    shape : (rows, cols)
        Expected shape; ``None`` for a free dimension.

    Raises
    ------
    DimensionError
        On a wrong shape, a non-numeric or a non-finite entry, naming ``name``.
    """
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DimensionError(f"{name} is not a numeric matrix: {exc}") from None
    if arr.ndim == 0 and shape == (1, 1):
        arr = arr.reshape(1, 1)
    if arr.ndim != 2:
        raise DimensionError(f"{name} must be 2-D, got an array of shape {arr.shape}")
    expected = tuple(a if e is None else e for a, e in zip(arr.shape, shape, strict=True))
    if arr.shape != expected:
        raise DimensionError(f"{name} has shape {arr.shape}, expected {expected}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise DimensionError(
            f"{name} has a non-finite entry at [{bad[0]}, {bad[1]}]: {arr[tuple(bad)]}"
        )
    arr.setflags(write=False)
    return arr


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
        A = as_matrix("A", self.A, (None, None))
        n = A.shape[0]
        if A.shape != (n, n):
            raise DimensionError(f"A has shape {A.shape}, expected a square matrix")
        B = as_matrix("B", self.B, (n, None))
        m = B.shape[1]
        C = as_matrix("C", self.C, (None, n))
        p = C.shape[0]
        D = as_matrix("D", self.D, (p, m))
        set_ = object.__setattr__
        set_(self, "A", A)
        set_(self, "B", B)
        set_(self, "C", C)
        set_(self, "D", D)
        if self.K is not None:
            set_(self, "K", as_matrix("K", self.K, (n, p)))
        if self.noise_covariance is not None:
            R = as_matrix("noise_covariance", self.noise_covariance, (p, p))
            if not np.allclose(R, R.T, rtol=1e-8, atol=1e-12 * max(1.0, float(np.abs(R).max()))):
                raise DimensionError("noise_covariance is not symmetric")
            set_(self, "noise_covariance", R)
        dt = float(self.dt_s)
        if not np.isfinite(dt) or dt <= 0:
            raise DimensionError(f"dt_s must be a positive number of seconds, got {self.dt_s}")
        set_(self, "dt_s", dt)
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
        Tm = as_matrix("T", T, (self.n_states, self.n_states))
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
    shape: NDArray[np.complex128]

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
