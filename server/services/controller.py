"""LQG controller designs on stored models, against the SISO velocity loops in operation.

:func:`design_controller` is synchronous and takes a second or two on a 30-state model
(the weight iterations of :func:`observer.tune_lqg`, the margins on a dense grid): the
route runs it in a thread. The reference it is compared with is the suspensions' present
diagonal SISO velocity damping, ``recordings.sim.DampingLoops`` with the gains the
simulator operates (``damping_loops`` of the nominal plant: Q 7 on IP-x and IP-z, Q 9 on
IP-ty), each loop closed from ``<dof>Lvdt`` to ``<dof>Corr`` of the model. Designs are
kept in memory (the last :data:`MAX_DESIGNS`) so that their exports can be fetched.
"""

from __future__ import annotations

import functools
import threading
import uuid
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

import observer
from observer import LoopComparison, LqgController, StateSpaceModel
from recordings import DampingLoops, damping_loops, superattenuator_plant

from .errors import InvalidInputError, NotFoundError
from .models import StoredModel

__all__ = [
    "MAX_DESIGNS",
    "ControllerStore",
    "Design",
    "DesignRequest",
    "design_controller",
    "design_view",
    "siso_reference",
]

#: Designs kept for their export links.
MAX_DESIGNS = 32
_DOFS = ("x", "z", "ty")


@dataclass(frozen=True)
class DesignRequest:
    """What the client asked for (already typed by the route's schema)."""

    target_damping: list[float | None] | None
    mode_weights: list[float] | None
    effort_limits: list[float] | None
    export_rate_hz: float | None
    min_disk_margin: float
    band_hz: tuple[float, float]


@dataclass(frozen=True)
class Design:
    """One design: its id, the model it is for, the controller and its comparison."""

    id: str
    model_id: str
    lqg: LqgController
    comparison: LoopComparison | None
    siso_gains: tuple[float, float, float] | None
    export_rate_hz: float


@functools.cache
def _operated_gains() -> tuple[float, float, float]:
    """Return the gains the simulator runs its loops with (its nominal plant, default targets)."""
    return damping_loops(superattenuator_plant(0)).gains


def siso_reference(model: StateSpaceModel) -> tuple[StateSpaceModel, tuple[float, float, float]]:
    """Return the SISO velocity loops as a controller of ``model`` (sensors to coils).

    Raises
    ------
    InvalidInputError
        When the model lacks one of the loops' pairs ``<dof>Lvdt -> <dof>Corr``.
    """
    ins, outs = list(model.input_names), list(model.output_names)
    missing = [
        f"{d}Lvdt -> {d}Corr" for d in _DOFS if f"{d}Corr" not in ins or f"{d}Lvdt" not in outs
    ]
    if missing:
        raise InvalidInputError(
            f"the model has no {', '.join(missing)}: the SISO velocity loops it is compared "
            f"with close each dof's LVDT on its coil (inputs {ins}, outputs {outs})"
        )
    gains = _operated_gains()
    Ak, Bk, Ck, Dk = DampingLoops(gains, 1.0, model.sample_rate_hz).state_space()
    B = np.zeros((3, model.n_outputs))
    C = np.zeros((model.n_inputs, 3))
    D = np.zeros((model.n_inputs, model.n_outputs))
    for k, d in enumerate(_DOFS):
        i, j = ins.index(f"{d}Corr"), outs.index(f"{d}Lvdt")
        B[k, j] = Bk[k, k]
        C[i, k] = Ck[k, k]
        D[i, j] = Dk[k, k]
    ref = StateSpaceModel(
        Ak, B, C, D, model.dt_s, input_names=model.output_names,
        output_names=model.input_names, name="SISO velocity loops",
    )  # fmt: skip
    return ref, gains


def _targets(req: DesignRequest, n_modes: int) -> dict[int, float]:
    tg = req.target_damping or []
    if len(tg) != n_modes:
        raise InvalidInputError(
            f"target_damping has {len(tg)} entries, expected {n_modes}: one per mode of the "
            "model's mode table (null leaves a mode alone)"
        )
    out = {i: float(z) for i, z in enumerate(tg) if z is not None}
    if not out:
        raise InvalidInputError("target_damping names no mode: give at least one a number")
    return out


def design_controller(stored: StoredModel, req: DesignRequest) -> Design:
    """Design the LQG regulator of a stored model and compare it with the SISO loops.

    Raises
    ------
    InvalidInputError
        Both or neither of ``target_damping`` and ``mode_weights``; wrong sizes.
    observer.ObserverError
        From the design (no K, target above 1, unobservable, unstabilisable, unstable or
        non-robust loop), each with its sentence.
    """
    model = stored.model
    if (req.target_damping is None) == (req.mode_weights is None):
        raise InvalidInputError("give either target_damping (one per mode) or mode_weights")
    if model.K is None:
        raise observer.ControllerDesignError(
            "the model has no K: an LQG regulator needs the identified innovation-form "
            "predictor (identify the model from recordings, or upload one with K)"
        )
    m = model.n_inputs
    limits = np.ones(m) if req.effort_limits is None else np.asarray(req.effort_limits)
    if limits.shape != (m,):
        raise InvalidInputError(
            f"effort_limits has {limits.size} entries, expected {m}: one per coil "
            f"({', '.join(model.input_names)})"
        )
    if req.mode_weights is not None:
        lqg = observer.lqg_regulator(
            model, req.mode_weights, limits, min_disk_margin=req.min_disk_margin
        )
    else:
        n_modes = len(observer.modal_form(model).modes)
        lqg = observer.tune_lqg(
            model, _targets(req, n_modes), limits, min_disk_margin=req.min_disk_margin
        )
    comparison, gains = None, None
    try:
        ref, gains = siso_reference(model)
    except InvalidInputError:
        ref = None
    if ref is not None and model.noise_covariance is not None:
        comparison = observer.compare_loops(lqg, ref, band_hz=req.band_hz)
    rate = float(req.export_rate_hz or model.sample_rate_hz)
    return Design(uuid.uuid4().hex[:12], stored.id, lqg, comparison, gains, rate)


class ControllerStore:
    """The last :data:`MAX_DESIGNS` designs, by id (in memory: a design is cheap to redo)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._designs: OrderedDict[str, Design] = OrderedDict()

    def add(self, design: Design) -> None:
        """Keep a design, dropping the oldest beyond :data:`MAX_DESIGNS`."""
        with self._lock:
            self._designs[design.id] = design
            while len(self._designs) > MAX_DESIGNS:
                self._designs.popitem(last=False)

    def get(self, model_id: str, design_id: str) -> Design:
        """Return a design of ``model_id``, or a 404 sentence."""
        with self._lock:
            d = self._designs.get(design_id)
        if d is None or d.model_id != model_id:
            raise NotFoundError(
                f"no controller {design_id!r} of model {model_id!r} (designs are kept in "
                f"memory, the last {MAX_DESIGNS}; design it again)"
            )
        return d


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _pole(z: complex, dt_s: float) -> dict[str, Any]:
    """Return a discrete pole with its continuous frequency and damping (``s = ln z / dt``)."""
    out: dict[str, Any] = {"real": float(z.real), "imag": float(z.imag)}
    if abs(z) == 0.0:  # a deadbeat pole: infinitely fast, no oscillation
        return {**out, "frequency_hz": None, "damping_ratio": 1.0}
    s = np.log(complex(z)) / dt_s
    w = abs(s)
    return {
        **out,
        "frequency_hz": float(w / (2 * np.pi)),
        "damping_ratio": float(-s.real / w) if w > 0 else 1.0,
    }


def design_view(d: Design) -> dict[str, Any]:
    """Return the body of ``POST /api/models/{id}/controller``."""
    lqg, cmp_ = d.lqg, d.comparison
    dt = lqg.design_model.dt_s
    modes = []
    for md in lqg.modes:
        ref = cmp_.modes[md.index] if cmp_ is not None else None
        modes.append(
            {
                "index": md.index,
                "frequency_hz": md.frequency_hz,
                "open_damping": md.damping_ratio,
                "siso_damping": _finite(ref.reference_damping_ratio) if ref else None,
                "lqg_damping": md.closed_damping_ratio,
                "lqg_frequency_hz": md.closed_frequency_hz,
                "target_damping": md.target_damping,
                "weight": md.weight,
            }
        )
    upper = lqg.closed_loop_poles[lqg.closed_loop_poles.imag >= 0]
    band: dict[str, Any] | None = None
    if cmp_ is not None:
        band = {
            "band_hz": list(cmp_.band_hz),
            "outputs": list(cmp_.output_names),
            "open": [_finite(v) for v in cmp_.rms_open],
            "siso": [_finite(v) for v in cmp_.rms_reference],
            "lqg": [_finite(v) for v in cmp_.rms_lqg],
            "basis": "sensor readouts predicted on the model, driven by its innovations",
        }
    url = f"/api/models/{d.model_id}/controller/{d.id}"
    return {
        "id": d.id,
        "model": d.model_id,
        "sample_rate_hz": lqg.controller.sample_rate_hz,
        "iterations": lqg.iterations,
        "inputs": list(lqg.controller.input_names),
        "outputs": list(lqg.controller.output_names),
        "modes": modes,
        "closed_loop_poles": [_pole(z, dt) for z in upper],
        "robustness": {
            "disk_margin": lqg.disk_margin,
            "disk_margin_coils": lqg.disk_margin_input,
            "disk_margin_sensors": lqg.disk_margin_output,
            "sensitivity_peak": lqg.sensitivity_peak,
            "siso_disk_margin": _finite(cmp_.reference_disk_margin) if cmp_ else None,
        },
        "band_rms": band,
        "siso_gains": list(d.siso_gains) if d.siso_gains else None,
        "exports": {
            "rate_hz": d.export_rate_hz,
            "statespace": f"{url}/statespace?rate_hz={d.export_rate_hz!r}",
            "sos": f"{url}/sos?rate_hz={d.export_rate_hz!r}",
        },
    }
