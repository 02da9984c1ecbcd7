"""modescope observer core: pure numerics for identification and modal observers.

Imports numpy and scipy only (python-control in :mod:`observer.interop` alone).
"""

from .errors import (
    DimensionError,
    IdentificationError,
    NotObservableError,
    NumericalError,
    ObserverError,
)
from .types import ModalModel, Mode, StateSpaceModel

__all__ = [
    "DimensionError",
    "IdentificationError",
    "ModalModel",
    "Mode",
    "NotObservableError",
    "NumericalError",
    "ObserverError",
    "StateSpaceModel",
]
