"""Exceptions of the observer package.

Every error is also a built-in exception (``DimensionError`` is a ``ValueError``), so
callers that know nothing of modescope still catch it, and the server maps the whole
tree to HTTP status codes in one place.
"""

from __future__ import annotations

__all__ = [
    "DimensionError",
    "IdentificationError",
    "ModelDocumentError",
    "NotObservableError",
    "NumericalError",
    "ObserverError",
]


class ObserverError(Exception):
    """Base of every error raised by :mod:`observer`."""


class DimensionError(ObserverError, ValueError):
    """An array has the wrong shape, or holds NaN or infinite values.

    The message names the culprit and the expected shape, e.g.
    ``C has shape (30, 3), expected (3, 30)``.
    """


class IdentificationError(ObserverError, ValueError):
    """The data cannot support the identification asked for.

    Too few samples for the horizon, an order above what the data support,
    mismatched segment lengths, non-finite samples.
    """


class NumericalError(ObserverError, ArithmeticError):
    """A numerical solver failed (Riccati or Lyapunov equation, eigen-decomposition)."""


class NotObservableError(ObserverError, ValueError):
    """The model is not observable (or not detectable) from its outputs."""


class ModelDocumentError(ObserverError, ValueError):
    """A model document or model file is malformed, unsupported or unsafe.

    Missing keys, a wrong format tag, names that do not match the matrices, an unknown
    file type, a pickled object inside an ``.npz``. The message names the key or the
    file part at fault.
    """
