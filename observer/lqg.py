"""Discrete LQG regulator on an identified innovation model: the controller the paper points to.

The observer is the model's own steady-state predictor (:class:`~observer.KalmanObserver`
with the identified ``K``); the regulator is the discrete LQR of the model in real modal
form (:func:`~observer.modal_form`), with a weight per mode on its modal coordinates and
Bryson's rule for the coils (``R = diag(1 / u_max^2)``). The certainty-equivalent
controller from sensors to coils, predictor form (Anderson & Moore 1990, Optimal Control:
Linear Quadratic Methods, sec. 8.2, p. 212; Franklin, Powell & Workman 1998, sec. 8.6,
p. 343)::

    x^[k+1] = (A - B F - K (C - D F)) x^[k] + K y[k]
    u[k]    = -F x^[k]

so the closed loop on the model has the poles of ``A - B F`` (the regulator) and of
``A - K C`` (the observer): the separation principle, checked on the assembled loop.
:func:`tune_lqg` iterates the modal weights until each targeted mode's closed-loop damping
meets its target. python-control is imported lazily (``dlqr``), so ``import observer``
works without it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.linalg as la
from numpy.typing import ArrayLike

from . import _lqg_loop as loop
from . import _validation as check
from ._lqg_compare import LoopComparison, ModeComparison, compare_loops
from ._lqg_export import (
    ControllerSections,
    controller_document,
    controller_sections,
    resample_controller,
)
from ._lqg_types import (
    ControllerDesignError,
    LqgController,
    ModeDamping,
    NonRobustLoopError,
    NotStabilizableError,
)
from .errors import DimensionError, NotObservableError
from .gramians import observability
from .modal import modal_form
from .types import ComplexArray, FloatArray, ModalModel, StateSpaceModel

__all__ = [
    "ControllerDesignError",
    "ControllerSections",
    "LoopComparison",
    "LqgController",
    "ModeComparison",
    "ModeDamping",
    "NonRobustLoopError",
    "NotStabilizableError",
    "compare_loops",
    "controller_document",
    "controller_sections",
    "lqg_regulator",
    "resample_controller",
    "tune_lqg",
]

#: Below this disk margin a loop is refused (gain margin [0.6, 1.67], phase +-28 deg).
MIN_DISK_MARGIN = 0.5
#: A mode whose modal rows of B are this small against B's largest is not reachable.
_REACH_TOL = 1e-9


def _eig(M: FloatArray) -> ComplexArray:
    return np.asarray(la.eigvals(M), dtype=np.complex128)


def _control() -> Any:
    try:
        import control
    except ImportError as exc:  # pragma: no cover - a runtime dependency
        raise ImportError(
            "python-control is needed for the LQG design: pip install control"
        ) from exc
    return control


def _prepare(model: StateSpaceModel, effort_limits: ArrayLike) -> tuple[ModalModel, FloatArray]:
    """Validate the model and the effort limits; return the modal form and ``R``."""
    if model.K is None:
        raise ControllerDesignError(
            "the model has no K: an LQG regulator needs the identified innovation-form "
            "predictor (identify it with n4sid, or give it a K from steady_state_kalman)"
        )
    m = model.n_inputs
    lim = np.asarray(effort_limits, dtype=np.float64)
    if lim.ndim == 0:
        lim = np.full(m, float(lim))
    if lim.shape != (m,):
        raise DimensionError(
            f"effort_limits has shape {lim.shape}, expected ({m},): one limit per input "
            f"({', '.join(model.input_names)})"
        )
    if not np.all(np.isfinite(lim)) or np.any(lim <= 0):
        raise ControllerDesignError(
            f"effort_limits must be finite and positive, got {lim.tolist()}"
        )
    obs = observability(model)
    if not obs.observable:
        poles = ", ".join(f"{z:.4g}" for z in obs.unobservable_poles)
        raise NotObservableError(
            f"the model is not observable from its outputs (poles {poles}): the observer "
            "cannot estimate the states the regulator feeds back"
        )
    mm = modal_form(model)
    rho = np.abs(la.eigvals(mm.model.A - mm.model.K @ mm.model.C))  # type: ignore[operator]
    if rho.max() >= 1.0:
        raise ControllerDesignError(f"A - K C has spectral radius {rho.max():.6g} >= 1")
    return mm, np.diag(1.0 / lim**2)


def _reachable(mm: ModalModel) -> FloatArray:
    """Per mode, the norm of its modal rows of ``B`` over the largest such norm."""
    B = mm.model.B
    norms = np.array([np.linalg.norm(B[list(md.states)]) for md in mm.modes])
    return np.asarray(norms / max(float(norms.max()), 1e-300), dtype=np.float64)


def _check_stabilizable(mm: ModalModel, w: FloatArray, reach: FloatArray) -> None:
    for md, wi, r in zip(mm.modes, w, reach, strict=True):
        unstable = abs(md.pole) >= 1.0
        if r < _REACH_TOL and (unstable or wi > 0):
            why = "is unstable" if unstable else "has a weight"
            raise NotStabilizableError(
                f"mode {md.index} ({md.frequency_hz:.4g} Hz) {why} but is not reachable from "
                f"the inputs ({', '.join(mm.model.input_names)}): the model is not "
                "stabilisable there"
            )


def _lqr(mm: ModalModel, w: FloatArray, R: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``F, P, Q`` of the modal-weighted discrete LQR, by python-control's ``dlqr``."""
    A, B = mm.model.A, mm.model.B
    d = np.zeros(A.shape[0])
    for md, wi in zip(mm.modes, w, strict=True):
        d[list(md.states)] = wi
    Q = np.diag(d)
    try:
        F, P, _ = _control().dlqr(A, B, Q, R, method="scipy")
    except Exception as exc:  # slycot or scipy: no stabilising solution
        raise NotStabilizableError(
            f"the regulator Riccati equation has no solution ({exc})"
        ) from None
    return np.asarray(F, dtype=np.float64), np.asarray(P, dtype=np.float64), Q


def _mode_damping(mm: ModalModel, z_cl: ComplexArray) -> list[tuple[float, float]]:
    """Each mode's closed-loop (frequency, damping) from the regulator poles."""
    dt = mm.model.dt_s
    s_ol = loop.continuous_poles(np.array([md.pole for md in mm.modes]), dt)
    s_cl = loop.continuous_poles(loop.upper_poles(z_cl), dt)
    idx = loop.match_poles(s_ol, s_cl)
    out = []
    for j in idx:
        s = s_cl[j]
        w = abs(s)
        out.append((float(w / (2 * np.pi)), float(-s.real / w) if w > 0 else 1.0))
    return out


def _weights(mm: ModalModel, mode_weights: ArrayLike) -> FloatArray:
    w = np.asarray(mode_weights, dtype=np.float64)
    k = len(mm.modes)
    if w.shape != (k,):
        raise DimensionError(
            f"mode_weights has shape {w.shape}, expected ({k},): one weight per mode of the "
            "model's mode table (modal_form(model).modes)"
        )
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ControllerDesignError(f"mode_weights must be finite and >= 0, got {w.tolist()}")
    return w


def lqg_regulator(
    model: StateSpaceModel,
    mode_weights: ArrayLike,
    effort_limits: ArrayLike,
    *,
    min_disk_margin: float = MIN_DISK_MARGIN,
) -> LqgController:
    """Discrete LQG regulator with given weights per mode, on the model's own observer.

    Parameters
    ----------
    model : StateSpaceModel
        Identified innovation model with ``K`` (any coordinates; the design uses its
        balanced modal form).
    mode_weights : (n_modes,) array_like
        Weight ``q_i >= 0`` of each mode of ``modal_form(model).modes``: the cost has
        ``q_i |z_i|^2`` for the mode's modal states ``z_i``; 0 leaves a mode alone.
    effort_limits : (m,) array_like or float
        The drive each input may use, in input units (N, N m): ``R = diag(1 / u_max^2)``.
    min_disk_margin : float
        Loops below this symmetric disk margin (at the coils or at the sensors) are refused.

    Returns
    -------
    LqgController

    Raises
    ------
    ControllerDesignError
        No ``K``; negative or non-finite weights or limits.
    DimensionError
        Weights or limits of the wrong size.
    NotObservableError
        The model is not observable.
    NotStabilizableError
        An unstable or weighted mode is not reachable from the inputs.
    NonRobustLoopError
        The loop on the model is unstable or its disk margin is below ``min_disk_margin``.
    """
    mm, R = _prepare(model, effort_limits)
    w = _weights(mm, mode_weights)
    _check_stabilizable(mm, w, _reachable(mm))
    F, P, Q = _lqr(mm, w, R)
    return _assemble(mm, w, F, P, Q, R, None, 0, min_disk_margin)


def tune_lqg(
    model: StateSpaceModel,
    target_damping: Mapping[int, float],
    effort_limits: ArrayLike,
    *,
    tolerance: float = 0.1,
    max_iterations: int = 60,
    min_disk_margin: float = MIN_DISK_MARGIN,
) -> LqgController:
    """LQG regulator whose weights bring the targeted modes to their damping.

    Each targeted mode's weight is rescaled by the damping still missing over the
    damping it added (the added damping is nearly proportional to the weight while it is
    small), damped for the coupling of neighbouring modes, until every targeted mode's
    closed-loop damping lies within ``tolerance / 4`` of its target (so the reported
    damping is well within ``tolerance``); untargeted modes keep weight 0.

    Parameters
    ----------
    model : StateSpaceModel
        As :func:`lqg_regulator`.
    target_damping : mapping of int to float
        Mode index (in ``modal_form(model).modes``) to its closed-loop damping ratio, in
        (0, 1], above the mode's open-loop damping.
    effort_limits : (m,) array_like or float
    tolerance : float
        Relative tolerance on the damping reached.
    max_iterations : int
    min_disk_margin : float

    Returns
    -------
    LqgController
        With each targeted mode's ``target_damping`` and the iterations used.

    Raises
    ------
    ControllerDesignError
        As :func:`lqg_regulator`; a target outside (0, 1], at or below the mode's
        open-loop damping, an unknown mode index, or a target not reached.
    """
    mm, R = _prepare(model, effort_limits)
    k = len(mm.modes)
    if not target_damping:
        raise ControllerDesignError("target_damping is empty: name at least one mode")
    targets: dict[int, float] = {}
    for i, z in target_damping.items():
        if not isinstance(i, int | np.integer) or not 0 <= int(i) < k:
            raise ControllerDesignError(f"mode {i!r} is not in the model's mode table (0..{k - 1})")
        zt = float(z)
        if not (np.isfinite(zt) and 0.0 < zt <= 1.0):
            raise ControllerDesignError(f"target damping of mode {i} is {z}: it must lie in (0, 1]")
        if zt <= mm.modes[int(i)].damping_ratio:
            raise ControllerDesignError(
                f"target damping {zt:.4g} of mode {i} is not above its open-loop damping "
                f"{mm.modes[int(i)].damping_ratio:.4g}: a regulator adds damping"
            )
        targets[int(i)] = zt
    check.positive_number("tolerance", tolerance)
    check.positive_integer("max_iterations", max_iterations)
    idx = np.array(sorted(targets))
    zt_arr = np.array([targets[i] for i in idx])
    z0 = np.array([mm.modes[i].damping_ratio for i in idx])
    w = np.zeros(k)
    _check_stabilizable(mm, np.where(np.isin(np.arange(k), idx), 1.0, 0.0), _reachable(mm))
    B = mm.model.B
    # start where a mode's weight is comparable to its drive cost: q ~ |R| / |B_i|^2
    for i in idx:
        bi = float(np.linalg.norm(B[list(mm.modes[i].states)]))
        w[i] = 1e-2 * float(np.trace(R)) / max(bi * bi, 1e-300)
    for it in range(1, max_iterations + 1):
        F, P, Q = _lqr(mm, w, R)
        got = np.array([zz for _, zz in _mode_damping(mm, _eig(mm.model.A - B @ F))])[idx]
        err = got / zt_arr - 1.0
        if np.all(np.abs(err) < tolerance / 4):
            return _assemble(mm, w, F, P, Q, R, targets, it, min_disk_margin)
        ratio = (zt_arr - z0) / np.maximum(got - z0, 1e-6 * zt_arr)
        w[idx] *= np.clip(ratio, 1e-2, 1e2) ** 0.8
        if np.any(w[idx] > 1e30):
            break
    worst = int(np.argmax(np.abs(err)))
    raise ControllerDesignError(
        f"mode {idx[worst]} reaches damping {got[worst]:.4g} against its target "
        f"{zt_arr[worst]:.4g} after {max_iterations} iterations: the target is out of reach "
        "with these effort limits"
    )


def _assemble(
    mm: ModalModel,
    w: FloatArray,
    F: FloatArray,
    P: FloatArray,
    Q: FloatArray,
    R: FloatArray,
    targets: dict[int, float] | None,
    iterations: int,
    min_disk_margin: float,
) -> LqgController:
    """Build the controller, its loop on the model and its robustness; refuse a poor loop."""
    md = mm.model
    A, B, C, D = md.A, md.B, md.C, md.D
    K: FloatArray = md.K  # type: ignore[assignment]
    ABF = A - B @ F
    res = A.T @ P @ A - A.T @ P @ B @ la.solve(R + B.T @ P @ B, B.T @ P @ A) + Q - P
    residual = float(
        np.abs(res).max() / max(float(np.abs(P).max()), float(np.abs(Q).max()), 1e-300)
    )
    ctrl = StateSpaceModel(
        A=ABF - K @ (C - D @ F),
        B=K,
        C=-F,
        D=np.zeros((md.n_inputs, md.n_outputs)),
        dt_s=md.dt_s,
        input_names=md.output_names,
        output_names=md.input_names,
        name=f"LQG regulator of {md.name}" if md.name else "LQG regulator",
    )
    z_cl = _eig(loop.feedback_matrix(md, ctrl))
    rho = float(np.abs(z_cl).max())
    if rho >= 1.0:
        raise NonRobustLoopError(
            f"the closed loop is unstable (spectral radius {rho:.6g}): change the weights"
        )
    freq = loop.robustness_grid(md.dt_s, z_cl)
    S_in, S_out = loop.sensitivities(md, ctrl, freq)
    dm_in, peak = loop.disk_margin(S_in)
    dm_out, _ = loop.disk_margin(S_out)
    dm = min(dm_in, dm_out)
    if dm < min_disk_margin:
        raise NonRobustLoopError(
            f"the loop's disk margin is {dm:.3g} (coils {dm_in:.3g}, sensors {dm_out:.3g}), "
            f"below {min_disk_margin:g}: lower the targets or raise the effort weights"
        )
    z_reg = _eig(ABF)
    cl = _mode_damping(mm, z_reg)
    tg = targets or {}
    modes = tuple(
        ModeDamping(
            index=m.index,
            frequency_hz=m.frequency_hz,
            damping_ratio=m.damping_ratio,
            closed_frequency_hz=f,
            closed_damping_ratio=z,
            weight=float(wi),
            target_damping=tg.get(m.index),
        )
        for m, (f, z), wi in zip(mm.modes, cl, w, strict=True)
    )
    return LqgController(
        controller=ctrl,
        design_model=md,
        regulator_gain=F,
        observer_gain=K,
        state_weight=Q,
        effort_weight=R,
        riccati_solution=P,
        riccati_residual=residual,
        regulator_poles=z_reg,
        observer_poles=_eig(A - K @ C),
        closed_loop_poles=z_cl,
        modes=modes,
        disk_margin=dm,
        disk_margin_input=dm_in,
        disk_margin_output=dm_out,
        sensitivity_peak=peak,
        iterations=iterations,
    )
