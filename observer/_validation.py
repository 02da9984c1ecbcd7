"""Checks of arrays and numbers at the observer's public boundary, naming the culprit.

Every public function of :mod:`observer` validates its inputs here, once, and raises
:class:`~observer.errors.DimensionError` with the argument's name and what was expected
(``C has shape (30, 3), expected (3, 30)``); private helpers trust their inputs. Each check
returns the value converted (a float64 array, a float), so the caller uses what was checked.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
import scipy.linalg as la
from numpy.typing import ArrayLike

from .errors import DimensionError

if TYPE_CHECKING:  # types.py validates its fields with these checks
    from .types import FloatArray

__all__ = [
    "choice",
    "frequencies_hz",
    "matrix",
    "out_buffer",
    "positive_definite",
    "positive_integer",
    "positive_number",
    "positive_semidefinite",
    "signals",
    "square",
    "symmetric",
    "vector",
]

_T = TypeVar("_T")


def _first_non_finite(arr: np.ndarray) -> tuple[int, ...] | None:
    if np.isfinite(arr).all():  # the method, not np.all: a third of a 1-sample update's check
        return None
    return tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])


def matrix(name: str, value: ArrayLike, shape: tuple[int | None, int | None]) -> FloatArray:
    """Return a read-only float64 copy of one matrix, checked.

    Parameters
    ----------
    name : str
        The matrix's name, used in the error message.
    value : array_like
        The matrix. A 1-D array is refused: the caller must say which way it points (a
        scalar passes for an expected ``(1, 1)``).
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
    bad = _first_non_finite(arr)
    if bad is not None:
        raise DimensionError(f"{name} has a non-finite entry at [{bad[0]}, {bad[1]}]: {arr[bad]}")
    arr.setflags(write=False)
    return arr


def square(name: str, value: ArrayLike) -> FloatArray:
    """Return a checked square matrix (as :func:`matrix`)."""
    arr = matrix(name, value, (None, None))
    if arr.shape[0] != arr.shape[1]:
        raise DimensionError(f"{name} has shape {arr.shape}, expected a square matrix")
    return arr


def vector(name: str, value: ArrayLike, n: int) -> FloatArray:
    """Return a writeable float64 ``(n,)`` copy of a vector given in any shape of n entries."""
    try:
        col = np.reshape(np.asarray(value, dtype=np.float64), (-1, 1))
    except (TypeError, ValueError) as exc:
        raise DimensionError(f"{name} is not a numeric vector: {exc}") from None
    return matrix(name, col, (n, 1))[:, 0].copy()


def symmetric(name: str, M: FloatArray) -> None:
    """Refuse a matrix that is not symmetric to rounding."""
    if not np.allclose(M, M.T, rtol=1e-8, atol=1e-12 * max(1.0, float(np.abs(M).max(initial=0)))):
        raise DimensionError(f"{name} is not symmetric")


def positive_definite(name: str, M: FloatArray) -> None:
    """Refuse a matrix that is not symmetric positive definite (a Cholesky factor exists)."""
    symmetric(name, M)
    try:
        la.cholesky(0.5 * (M + M.T), lower=True)
    except la.LinAlgError:
        raise DimensionError(f"{name} is not positive definite") from None


def positive_semidefinite(name: str, M: FloatArray) -> None:
    """Refuse a matrix that is not symmetric positive semi-definite (to rounding)."""
    symmetric(name, M)
    if M.shape[0] == 0:
        return
    low = float(la.eigvalsh(0.5 * (M + M.T))[0])
    if low < -1e-10 * max(1.0, float(np.abs(M).max())):
        raise DimensionError(f"{name} is not positive semi-definite (eigenvalue {low:.3g})")


def signals(
    name: str,
    value: ArrayLike | None,
    rows: int | None = None,
    n_samples: int | None = None,
    *,
    flat_ok: bool = True,
) -> FloatArray:
    """Return checked ``(n_channels, n_samples)`` signals as float64.

    Parameters
    ----------
    name : str
        The argument's name (``"u"``, ``"y"``).
    value : array_like or None
        The signals; None only when ``rows`` is 0 and ``n_samples`` is known (a model
        without inputs), which gives a ``(0, n_samples)`` array.
    rows : int, optional
        Expected number of channels; default any.
    n_samples : int, optional
        Expected number of samples; default any.
    flat_ok : bool
        Whether a 1-D array passes as one channel (when ``rows`` is None or 1).

    Raises
    ------
    DimensionError
        On a missing or non-numeric value, a wrong shape or length, a non-finite sample
        (naming its channel and index).
    """
    if value is None:
        if rows == 0 and n_samples is not None:
            return np.zeros((0, n_samples))
        raise DimensionError(f"{name} is missing")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DimensionError(f"{name} is not numeric: {exc}") from None
    if arr.ndim == 1 and flat_ok and rows in (None, 1):
        arr = arr[None, :]
    if arr.ndim != 2 or (rows is not None and arr.shape[0] != rows):
        want = "n_channels" if rows is None else str(rows)
        raise DimensionError(f"{name} has shape {arr.shape}, expected ({want}, n_samples)")
    if n_samples is not None and arr.shape[1] != n_samples:
        raise DimensionError(f"{name} has {arr.shape[1]} samples, expected {n_samples}")
    bad = _first_non_finite(arr)
    if bad is not None:
        raise DimensionError(f"{name} has a non-finite sample at channel {bad[0]}, index {bad[1]}")
    return arr


def frequencies_hz(name: str, value: ArrayLike) -> FloatArray:
    """Return checked frequencies: a 1-D array (a scalar passes) of finite values >= 0 Hz."""
    f = np.asarray(value, dtype=np.float64)
    if f.ndim == 0:
        f = f.reshape(1)
    if f.ndim != 1:
        raise DimensionError(f"{name} must be 1-D, got an array of shape {f.shape}")
    bad = _first_non_finite(f)
    if bad is not None:
        raise DimensionError(f"{name} has a non-finite entry at index {bad[0]}")
    if np.any(f < 0):
        raise DimensionError(f"{name} must be >= 0 Hz, got {float(f.min())}")
    return f


def positive_number(name: str, value: Any, what: str = "a positive number") -> float:
    """Return ``float(value)``, refusing anything but a finite number above zero."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise DimensionError(f"{name} must be {what}, got {value!r}") from None
    if not np.isfinite(x) or x <= 0:
        raise DimensionError(f"{name} must be {what}, got {value}")
    return x


def positive_integer(name: str, value: Any) -> int:
    """Return ``value``, refusing anything but an ``int`` of at least 1."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise DimensionError(f"{name} must be a positive integer, got {value!r}")
    return value


def choice(name: str, value: _T, options: Sequence[_T]) -> _T:
    """Return ``value``, refusing anything not among ``options``."""
    if value not in options:
        listed = ", ".join(repr(o) for o in options[:-1]) + f" or {options[-1]!r}"
        raise DimensionError(f"{name} must be {listed}, got {value!r}")
    return value


def out_buffer(out: Any, shape: tuple[int, int], inputs: Sequence[np.ndarray]) -> FloatArray:
    """Check a caller's result buffer: float64 ndarray of ``shape``, C-contiguous, writeable.

    It must not share memory with any of ``inputs`` (which the results would overwrite).
    """
    if not isinstance(out, np.ndarray):
        raise DimensionError(f"out must be a numpy array, got {type(out).__name__}")
    if out.shape != shape:
        raise DimensionError(f"out has shape {out.shape}, expected {shape} (samples, n + p)")
    if out.dtype != np.float64:
        raise DimensionError(f"out has dtype {out.dtype}, expected float64")
    if not out.flags.c_contiguous:
        raise DimensionError("out is not C-contiguous")
    if not out.flags.writeable:
        raise DimensionError("out is read-only")
    if any(np.may_share_memory(out, s) for s in inputs):
        raise DimensionError("out shares memory with u or y")
    return out
