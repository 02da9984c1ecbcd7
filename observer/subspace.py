"""Combined deterministic-stochastic subspace identification (N4SID family).

:func:`n4sid` runs five steps, each in its own private module, for long records of
lightly damped structures sampled far above their modes (the Virgo inverted pendulum:
0.035-2.4 Hz at 50 Hz):

1. **Band and rate** (:mod:`observer._subspace_step`). Each channel is scaled to unit
   variance; the subspace step runs on centred data low-passed and decimated by ``q``
   so that the block horizon covers the slow modes (at 50 Hz a 40-sample horizon is
   0.8 s, a tenth of the IP period, and the poles crowd at z = 1).
2. **Subspace step** (:mod:`observer._subspace_step`, the order in
   :mod:`observer._order`): N4SID, MOESP or CVA weighting of the LQ factor of the block
   Hankel matrix (Van Overschee & De Moor 1996, ch. 4, pp. 95-130; Verhaegen & Verdult
   2007, ch. 9, pp. 292-337); only the poles and output shapes are kept.
3. **Refinement** (:mod:`observer._refinement`, :mod:`observer._insertion`):
   output-error refinement of the continuous poles in the frequency domain by variable
   projection, and insertion of the modes the subspace step missed.
4. **Native rate** (:mod:`observer._realisation`): ``z = exp(s dt)`` at the data's own
   rate, residues, ``D``, offsets and initial states by linear least squares in the time
   domain; each mode's residue matrix is reduced to rank one.
5. **Stochastic part** (:mod:`observer._noise`): process and output noise fitted to the
   output-error residual's spectrum, then the Kalman DARE gives ``K`` and the innovation
   covariance.

Why this module is over 400 lines: most of it is :func:`n4sid`'s numpydoc (every
parameter, result field and refusal) and the result type; the steps themselves live in
the private modules named above.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from ._modal_regression import _Poles
from ._model_fit import _modal_blocks, fit_percent, simulation_residuals
from ._noise import _stochastic
from ._order import _choose_order
from ._realisation import _realise
from ._refinement import _refine_poles
from ._segments import _check_content, _validate
from ._subspace_step import _band_hz, _decimate, _poles_from_gamma, _select_poles, _subspace
from ._threads import one_blas_thread
from .errors import DimensionError, IdentificationError
from .types import ComplexArray, FloatArray, StateSpaceModel

__all__ = ["IdentificationResult", "n4sid"]

Weighting = Literal["N4SID", "MOESP", "CVA"]
_WEIGHTINGS = ("N4SID", "MOESP", "CVA")


@dataclass(frozen=True)
class IdentificationResult:
    """The outcome of :func:`n4sid`.

    Attributes
    ----------
    model : StateSpaceModel
        Innovation-form model at the data's own rate ``dt_s``, with ``K`` and
        ``noise_covariance`` (the innovation covariance), in real block-diagonal modal
        coordinates (2x2 blocks for complex pairs, 1x1 for real poles).
    singular_values : (i p,) array
        Singular values of the weighted projection the poles come from.
    order : int
        Model order ``n``.
    order_reason : str
        Why this order: given by the caller, or the criterion and its numbers.
    horizon : int
        Block rows ``i`` of the subspace step, in samples at the internal rate.
    weighting : str
        ``"N4SID"``, ``"MOESP"`` or ``"CVA"``.
    decimation : int
        Internal decimation factor ``q`` of the subspace and refinement steps (1 = none).
    band_hz : float
        Upper edge of the band of interest found in the data.
    fit_percent : (p,) array
        Simulation fit ``100 (1 - |y - y_sim| / |y - mean y|)`` per output on the
        estimation data, of the returned model itself (``y_sim`` its response to the
        inputs from rest in each segment, each segment's mean residual removed).
    prediction_fit_percent : (p,) array
        The same for the returned model's one-step prediction (``K``, from rest);
        never below the simulation fit, since ``K = 0`` is one of the candidates.
    steps : tuple of str
        The post-processing steps applied and why (each kept only when it does not
        lower the mean simulation fit on the estimation data), and the noise model.
    warnings : tuple of str
        What is doubtful about the data (a constant input, an output that copies
        another, a short record, an input far from white); empty when nothing is.
    refinement_iterations : int
        Levenberg-Marquardt steps taken in the refinement (0 when disabled).
    timings_s : dict
        Wall-clock seconds per stage.
    canonical_correlations : (k,) array or None
        When the order was chosen from the data: the canonical correlations between
        future outputs (future inputs projected out) and the past that it was chosen
        from, largest first.
    order_criterion : (k,) array or None
        Bauer's criterion ``SVC(n)`` for ``n = 0, 1, ...``; the order is its minimiser.
    """

    model: StateSpaceModel
    singular_values: FloatArray
    order: int
    order_reason: str
    horizon: int
    weighting: str
    decimation: int
    band_hz: float
    fit_percent: FloatArray
    refinement_iterations: int
    prediction_fit_percent: FloatArray = field(default_factory=lambda: np.zeros(0))
    steps: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    timings_s: dict[str, float] = field(default_factory=dict)
    canonical_correlations: FloatArray | None = None
    order_criterion: FloatArray | None = None


# --------------------------------------------------------------------------- steps


class _Timer:
    """Wall-clock seconds per stage, and the caller's progress callback."""

    def __init__(self, progress: Callable[[float], None] | None) -> None:
        self.start = time.perf_counter()
        self.timings: dict[str, float] = {}
        self.progress = progress

    def tick(self, name: str, frac: float) -> None:
        self.timings[name] = time.perf_counter() - self.start - sum(self.timings.values())
        if self.progress is not None:
            self.progress(frac)


def _check_arguments(
    dt_s: float, weighting: str, order: int | None, decimation: int | None
) -> float:
    dt = float(dt_s)
    if not math.isfinite(dt) or dt <= 0:
        raise DimensionError(f"dt_s must be a positive number of seconds, got {dt_s}")
    if weighting not in _WEIGHTINGS:
        raise IdentificationError(
            f"weighting is {weighting!r}, expected one of {', '.join(_WEIGHTINGS)}"
        )
    if order is not None and (int(order) != order or order < 1):
        raise IdentificationError(f"order must be a positive integer, got {order}")
    if decimation is not None and (int(decimation) != decimation or decimation < 1):
        raise IdentificationError(f"decimation must be a positive integer, got {decimation}")
    return dt


@dataclass(frozen=True)
class _Data:
    """Unit-variance segments and how they were made.

    ``us``/``ys`` as measured (offsets kept), ``ud``/``yd`` centred and decimated by
    ``q`` for the subspace step; ``su``/``sy`` the scales, ``band`` the coherent band.
    """

    us: list[FloatArray]
    ys: list[FloatArray]
    ud: list[FloatArray]
    yd: list[FloatArray]
    su: FloatArray
    sy: FloatArray
    band: float
    q: int

    @property
    def m(self) -> int:
        return int(self.us[0].shape[0])

    @property
    def p(self) -> int:
        return int(self.ys[0].shape[0])


def _prepare(
    us: list[FloatArray], ys: list[FloatArray], dt: float, decimation: int | None
) -> _Data:
    """Step 1 of the module notes: scale, find the band, decimate."""
    # scale: identification is done in unit-variance channels; the subspace step sees
    # centred data, the later steps fit each segment's offset (exact for data at rest)
    fs = 1.0 / dt
    uc = [a - a.mean(axis=1, keepdims=True) for a in us]
    yc = [b - b.mean(axis=1, keepdims=True) for b in ys]
    su = np.sqrt(np.mean(np.hstack(uc) ** 2, axis=1))
    sy = np.sqrt(np.mean(np.hstack(yc) ** 2, axis=1))
    su[su == 0] = 1.0
    sy[sy == 0] = 1.0
    uc = [a / su[:, None] for a in uc]
    yc = [b / sy[:, None] for b in yc]
    band, band_dec = _band_hz(uc, yc, fs)
    q = int(decimation) if decimation is not None else max(1, int(fs / (4.0 * band_dec)))
    return _Data(
        us=[a / su[:, None] for a in us],
        ys=[b / sy[:, None] for b in ys],
        ud=[_decimate(a, q) for a in uc],
        yd=[_decimate(b, q) for b in yc],
        su=su,
        sy=sy,
        band=band,
        q=q,
    )


def _horizon(data: _Data, horizon: int | None, n_req: int, order: int | None) -> int:
    """Block rows of the subspace step, checked against the data and the order."""
    m, p = data.m, data.p
    n_dec = [a.shape[1] for a in data.ud]
    if horizon is None:
        # four times the order's block rows: the slow modes need the span, and the
        # Gram matrix costs only (2 i (m + p))^2 N
        i = max(math.ceil(4 * n_req / p), 15)
        i = int(min(i, max(2, (max(n_dec) + 1) // (4 * (m + p) + 2))))
    else:
        i = int(horizon)
        if i != horizon or i < 1:
            raise IdentificationError(f"horizon must be a positive integer, got {horizon}")
    cols = sum(max(0, nd - 2 * i + 1) for nd in n_dec)
    need = 2 * i * (m + p)
    if cols < need:
        raise IdentificationError(
            f"too few samples for horizon {i}: the block Hankel matrix has {cols} columns "
            f"but needs at least {need} (2 i (m + p)); segments have "
            f"{[a.shape[1] for a in data.us]} samples ({n_dec} after decimation by {data.q})"
        )
    n_max = i * p
    if order is not None and order > n_max - 1:
        raise IdentificationError(
            f"order {order} is above what the data support with horizon {i}: "
            f"at most {n_max - 1} (i p - 1); give a longer horizon or a lower order"
        )
    return i


def _unscale(
    data: _Data,
    mats: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    dt: float,
    names: tuple[tuple[str, ...], tuple[str, ...]],
    metadata: dict[str, Any],
) -> StateSpaceModel:
    """Return the model ``(A, B, C, D, K, Re)`` in data units (``y = Sy y'``, ``u = Su u'``)."""
    A, B, C, D, K, Re = mats
    su, sy = data.su, data.sy
    Rs = Re * sy[:, None] * sy[None, :]
    return StateSpaceModel(
        A=A,
        B=B / su[None, :],
        C=C * sy[:, None],
        D=D * sy[:, None] / su[None, :],
        dt_s=dt,
        K=K / sy[None, :],
        noise_covariance=0.5 * (Rs + Rs.T),
        input_names=names[0],
        output_names=names[1],
        name="n4sid",
        metadata=metadata,
    )


def _best_realisation(
    data: _Data,
    variants: list[tuple[str, _Poles, ComplexArray]],
    dt: float,
    *,
    rank_one: bool,
) -> tuple[
    tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    list[FloatArray],
    FloatArray,
    list[str],
]:
    """Realise each pole set, keep the one whose returned model fits best.

    ``variants`` runs from the most processed (refined, damping floors) to the least
    (the subspace step's poles); a step is kept only when its model's mean simulation
    fit on the estimation data is not lower (ties keep it). Returns the matrices, the
    residual per segment, the fit per output and the steps' account (the kept variant,
    the residue ranks).
    """
    best: tuple[float, int] | None = None
    out = []
    for k, (_, poles, shapes) in enumerate(variants):
        A, B, C, D, ranks = _realise(data.us, data.ys, poles, shapes, dt, rank_one=rank_one)
        res = simulation_residuals(A, B, C, D, data.us, data.ys)
        fit = fit_percent(res, data.ys)
        out.append(((A, B, C, D), res, fit, ranks))
        score = float(np.mean(fit))
        if best is None or score > best[0] + 1e-9:
            best = (score, k)
    assert best is not None
    k = best[1]
    scores = ", ".join(
        f"{label} {float(np.mean(o[2])):.2f} %"
        for (label, _, _), o in zip(variants, out, strict=True)
    )
    steps = [f"{variants[k][0]} kept (mean simulation fit on the estimation data: {scores})"]
    mats, res, fit, ranks = out[k]
    steps.append(ranks)
    return mats, res, fit, steps


# --------------------------------------------------------------------------- public


def _one_blas_thread(func: Callable[..., IdentificationResult]) -> Any:
    """Run ``func`` with BLAS limited to one thread, whatever the environment says.

    The identification works on many small and narrow matrices (a few hundred rows),
    where a multi-threaded BLAS spends more time waking and synchronising threads than
    computing: measured on the 2-core machines, the bench plant's 1800 s experiment took
    1.6 s with one OpenBLAS thread and 2.7 s (quiet machine) to 10 s (loaded machine)
    with two. The limit is scoped to the call and shared with concurrent callers
    (:func:`observer._threads.one_blas_thread`).
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> IdentificationResult:
        with one_blas_thread():
            return func(*args, **kwargs)

    return wrapper


@_one_blas_thread
def n4sid(
    u: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    *,
    dt_s: float,
    order: int | None = None,
    horizon: int | None = None,
    weighting: Weighting = "N4SID",
    enforce_stability: bool = True,
    input_names: Sequence[str] | None = None,
    output_names: Sequence[str] | None = None,
    progress: Callable[[float], None] | None = None,
    decimation: int | None = None,
    refine: bool = True,
    max_iterations: int = 8,
    max_inserted_modes: int = 2,
    residue_ranks: Literal["one", "data"] | None = None,
) -> IdentificationResult:
    """Identify an innovation-form state-space model from input-output data.

    Parameters
    ----------
    u : (m, N) array, or list of (m, N_s) arrays
        Inputs, in any unit; a 1-D array is one channel. A list gives segments (separate
        experiments): correlations are accumulated per segment and never bridge a
        boundary, each segment gets its own initial state.
    y : (p, N) array, or list of (p, N_s) arrays
        Outputs, as many segments as ``u``, each as long as its ``u``.
    dt_s : float
        Sample period of the data in seconds.
    order : int, optional
        Model order ``n``. When omitted it is chosen from the data by Bauer's singular
        value criterion on the CVA canonical correlations (consistent, BIC-like
        penalty; ``order_reason`` gives the numbers), at most 60.
    residue_ranks : {"one", "data"}, optional
        ``"one"``: every mode's residue is truncated to rank one, so the model has the
        order's number of states. ``"data"``: each residue keeps the rank the data
        support (close or repeated modes become repeated blocks, more states than the
        order; ``steps`` says which). Default: ``"one"`` when ``order`` is given (a number
        of states the caller relies on, the paper's N = 30), ``"data"`` when it is chosen.
    horizon : int, optional
        Block rows ``i`` of the subspace step at the internal rate; by default
        ``max(ceil(4 n / p), 15)`` capped by the data.
    weighting : {"N4SID", "MOESP", "CVA"}
        Weighting of the subspace step (Van Overschee & De Moor 1996, Theorem 12,
        p. 99: ``W1 = I, W2 = I``; ``W1 = I, W2 = Pi_Uf^perp``; CVA ``W1 =
        ((Yf/Uf^perp)(Yf/Uf^perp)^T)^(-1/2)``).
    enforce_stability : bool
        Reflect subspace poles outside the unit circle inside it; refined poles are
        always kept stable.
    input_names, output_names : sequence of str, optional
        Signal names carried by the model.
    progress : callable, optional
        Called with the completed fraction, 0 to 1.
    decimation : int, optional
        Internal decimation factor of the subspace and refinement steps; by default
        chosen so that the internal Nyquist frequency is at least twice the band where
        the inputs are coherent with the outputs.
    refine : bool
        Run the output-error refinement of the poles (step 3 of the module notes).
    max_iterations : int
        Levenberg-Marquardt steps per refinement.
    max_inserted_modes : int
        Rounds of missed-mode insertion (up to three modes a round).

    Returns
    -------
    IdentificationResult
        The model at rate ``dt_s`` with ``K`` and ``noise_covariance``, and how it was
        obtained.

    Raises
    ------
    IdentificationError
        Non-finite samples (naming segment, channel and sample), mismatched lengths or
        segment counts, too few samples for the horizon, an order above what the data
        support, an unknown weighting.
    DimensionError
        Arrays of the wrong shape or a bad ``dt_s``.

    References
    ----------
    P. Van Overschee and B. De Moor, *Subspace Identification for Linear Systems*,
    Kluwer, 1996, ch. 3 pp. 57-93 (stochastic realisation), ch. 4 pp. 95-130 (combined
    algorithms, weightings). M. Verhaegen and V. Verdult, *Filtering and System
    Identification*, Cambridge, 2007, ch. 9, pp. 292-337.
    """
    timer = _Timer(progress)
    dt = _check_arguments(dt_s, weighting, order, decimation)
    us, ys = _validate(u, y)
    data_warnings = _check_content(us, ys)
    data = _prepare(us, ys, dt, decimation)
    timer.tick("prepare", 0.1)

    n_choice = _choose_order(data.ud, data.yd, 60) if order is None else None
    n_req = n_choice[0] if n_choice is not None else int(order or 10)
    i = _horizon(data, horizon, n_req, order)
    U, s = _subspace(data.ud, data.yd, i, weighting)
    if n_choice is not None:
        n, reason = min(n_choice[0], i * data.p - 1), n_choice[1]
        if n_choice[5]:
            data_warnings.append(f"order=None is doubtful here: {reason}")
    else:
        n, reason = int(order or 0), "given by the caller"
    timer.tick("subspace", 0.35)

    lam, shapes = _poles_from_gamma(U, s, n, data.p)
    poles, shapes = _select_poles(lam, shapes, dt * data.q, enforce_stability)
    iters = 0
    variants = [("subspace poles", poles, shapes)]
    if refine and np.any(~poles.real):
        floored, unfloored, shapes_r, iters = _refine_poles(
            data.us, data.ys, poles, shapes, dt, data.band, max_iterations, max_inserted_modes
        )
        # the refinement itself is always kept: on the bench's ty experiment the
        # subspace poles simulate better from rest (32 % against -212 %) but miss two
        # of the seven modes; only the damping floors compete on the fit
        variants = [("refined poles", unfloored, shapes_r)]
        if not np.array_equal(floored.s, unfloored.s):
            variants.insert(0, ("refined poles with damping floors", floored, shapes_r))
    timer.tick("refine", 0.75)

    ranks = residue_ranks or ("one" if order is not None else "data")
    (A, B, C, D), res_segs, fit, steps = _best_realisation(
        data, variants, dt, rank_one=ranks == "one"
    )
    timer.tick("native", 0.85)
    K, Re, noise_reason, pred_fit = _stochastic(
        (A, B, C, D), data.us, data.ys, res_segs, _modal_blocks(A)
    )
    steps.append(noise_reason)
    timer.tick("stochastic", 1.0)
    for j in np.nonzero(np.maximum(fit, pred_fit) < 5.0)[0]:
        data_warnings.append(
            f"output {j} is almost unexplained: simulation fit {fit[j]:.1f} %, one-step "
            f"prediction fit {pred_fit[j]:.1f} % on the estimation data (is it driven "
            f"by these inputs?)"
        )

    model = _unscale(
        data,
        (A, B, C, D, K, Re),
        dt,
        (tuple(input_names or ()), tuple(output_names or ())),
        {
            "method": f"n4sid/{weighting}",
            "decimation": data.q,
            "horizon": i,
            "noise_model": noise_reason,
        },
    )
    return IdentificationResult(
        model=model,
        singular_values=np.asarray(s, dtype=np.float64),
        order=n,
        order_reason=reason,
        horizon=i,
        weighting=weighting,
        decimation=data.q,
        band_hz=data.band,
        fit_percent=np.asarray(fit, dtype=np.float64),
        prediction_fit_percent=np.asarray(pred_fit, dtype=np.float64),
        steps=tuple(steps),
        warnings=tuple(data_warnings),
        refinement_iterations=iters,
        timings_s=timer.timings,
        canonical_correlations=None if n_choice is None else n_choice[2],
        order_criterion=None if n_choice is None else n_choice[3],
    )
