"""Value types and errors of :mod:`observer.lqg` (re-exported there)."""

from __future__ import annotations

from dataclasses import dataclass

from .errors import ObserverError
from .types import ComplexArray, FloatArray, StateSpaceModel

__all__ = [
    "ControllerDesignError",
    "LqgController",
    "ModeDamping",
    "NonRobustLoopError",
    "NotStabilizableError",
]


class ControllerDesignError(ObserverError, ValueError):
    """The controller asked for cannot be designed: the model or the weights say why."""


class NotStabilizableError(ControllerDesignError):
    """A mode that must move (unstable, or given a target) is not reachable from the inputs."""


class NonRobustLoopError(ControllerDesignError):
    """The weights give an unstable closed loop, or one below the required disk margin."""


@dataclass(frozen=True)
class ModeDamping:
    """One mode of the design model, open loop and under the regulator.

    Attributes
    ----------
    index : int
        Index in :func:`~observer.modal_form`'s mode table (by frequency).
    frequency_hz, damping_ratio : float
        Open loop.
    closed_frequency_hz, closed_damping_ratio : float
        Of the regulator pole (``eig(A - B F)``) the mode moved to (one-to-one matching);
        a real pole has damping 1.
    weight : float
        The mode's weight on its modal coordinates.
    target_damping : float or None
        The target :func:`tune_lqg` was given for it.
    """

    index: int
    frequency_hz: float
    damping_ratio: float
    closed_frequency_hz: float
    closed_damping_ratio: float
    weight: float
    target_damping: float | None = None


@dataclass(frozen=True, eq=False)
class LqgController:
    """A discrete LQG regulator and what it does to its design model.

    Attributes
    ----------
    controller : StateSpaceModel
        Sensors (the model's outputs) to coils (its inputs), ``u = K(z) y`` (the minus of
        negative feedback included), at the model's rate; states in the modal coordinates
        of ``design_model``; ``D = 0`` (one sample of computation time).
    design_model : StateSpaceModel
        The model in balanced real modal form, where the weights live.
    regulator_gain : (m, n) array
        ``F`` of ``u = -F x^``.
    observer_gain : (n, p) array
        The identified ``K`` in modal coordinates.
    state_weight : (n, n) array
        ``Q`` (diagonal: each mode's weight on its modal states).
    effort_weight : (m, m) array
        ``R = diag(1 / effort_limits^2)``.
    riccati_solution : (n, n) array
        ``P`` of the regulator DARE.
    riccati_residual : float
        Largest entry of the DARE residual over the largest of ``P`` and ``Q``.
    regulator_poles, observer_poles : (n,) complex arrays
        ``eig(A - B F)`` and ``eig(A - K C)``.
    closed_loop_poles : (2 n,) complex array
        Eigenvalues of the assembled loop (model and controller).
    modes : tuple of ModeDamping
    disk_margin : float
        The smaller of ``disk_margin_input`` (loop broken at the coils) and
        ``disk_margin_output`` (at the sensors): symmetric MIMO disk margins.
    sensitivity_peak : float
        ``max_w sigma_max(S_in)``, the input sensitivity's peak singular value.
    iterations : int
        Weight iterations of :func:`tune_lqg` (0 for :func:`lqg_regulator`).
    """

    controller: StateSpaceModel
    design_model: StateSpaceModel
    regulator_gain: FloatArray
    observer_gain: FloatArray
    state_weight: FloatArray
    effort_weight: FloatArray
    riccati_solution: FloatArray
    riccati_residual: float
    regulator_poles: ComplexArray
    observer_poles: ComplexArray
    closed_loop_poles: ComplexArray
    modes: tuple[ModeDamping, ...]
    disk_margin: float
    disk_margin_input: float
    disk_margin_output: float
    sensitivity_peak: float
    iterations: int = 0
