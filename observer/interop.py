"""python-control interop: the only module of :mod:`observer` that imports ``control``.

``control`` is imported lazily inside each function, so ``import observer`` works without
it; a clear ImportError says how to install it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import DimensionError
from .types import StateSpaceModel

__all__ = ["from_control", "to_control"]


def _control() -> Any:
    try:
        import control
    except ImportError as exc:  # pragma: no cover - the test extra installs it
        raise ImportError(
            "python-control is needed for this conversion: pip install 'control>=0.10' "
            "(or install modescope with its [test] extra)"
        ) from exc
    return control


def to_control(model: StateSpaceModel) -> Any:
    """Convert a model to a discrete ``control.StateSpace``.

    Parameters
    ----------
    model : StateSpaceModel
        The model; ``K`` and the noise covariance are not part of a ``StateSpace`` and
        are dropped.

    Returns
    -------
    control.StateSpace
        ``ss(A, B, C, D, dt_s)`` with the model's input and output names as labels.
    """
    ct = _control()
    return ct.ss(
        np.array(model.A),
        np.array(model.B),
        np.array(model.C),
        np.array(model.D),
        model.dt_s,
        inputs=list(model.input_names),
        outputs=list(model.output_names),
        name=model.name or None,
    )


def from_control(sys: Any, *, name: str = "") -> StateSpaceModel:
    """Convert a discrete ``control.StateSpace`` (or anything ``control.ss`` accepts).

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        A discrete-time system with a numeric sample period.
    name : str
        Name of the new model.

    Returns
    -------
    StateSpaceModel
        With ``dt_s = sys.dt`` and the system's signal labels as names.

    Raises
    ------
    DimensionError
        When the system is continuous time or its sample period is unspecified, or a
        matrix holds a non-finite entry (named).
    """
    ct = _control()
    ss = ct.ss(sys)
    dt = ss.dt
    if dt is None or dt is True or dt == 0:
        raise DimensionError(
            f"the system has dt={dt!r}: only discrete-time systems with a numeric sample "
            "period are supported (discretise with control.sample_system first)"
        )
    # StateSpaceModel checks the matrices (shapes, finiteness, naming them) and dt_s
    return StateSpaceModel(
        A=ss.A,
        B=ss.B,
        C=ss.C,
        D=ss.D,
        dt_s=dt,
        input_names=tuple(str(s) for s in ss.input_labels),
        output_names=tuple(str(s) for s in ss.output_labels),
        name=name,
    )
