"""Combined deterministic-stochastic subspace identification (N4SID family).

:func:`n4sid` runs five steps, each in its own private module, for long records of
lightly damped structures sampled far above their modes (the Virgo inverted pendulum:
0.035-2.4 Hz at 50 Hz):

1. **Band and rate** (:mod:`observer._subspace_data`). Each channel is scaled to unit
   variance; the subspace step runs on centred data low-passed and decimated by ``q``
   so that the block horizon covers the slow modes (at 50 Hz a 40-sample horizon is
   0.8 s, a tenth of the IP period, and the poles crowd at z = 1).
2. **Subspace step** (:mod:`observer._subspace_step`; the order in
   :mod:`observer._order`: Bauer's criterion, or validation on held-out data): N4SID,
   MOESP or CVA weighting of the LQ factor of the block Hankel matrix (Van Overschee
   & De Moor 1996, ch. 4, pp. 95-130; Verhaegen & Verdult 2007, ch. 9, pp. 292-337);
   only the poles and output shapes are kept.
3. **Refinement** (:mod:`observer._refinement`, :mod:`observer._insertion`):
   output-error refinement of the continuous poles in the frequency domain by variable
   projection, and insertion of the modes the subspace step missed.
4. **Native rate** (:mod:`observer._realisation`): ``z = exp(s dt)`` at the data's own
   rate, residues, ``D``, offsets and initial states by linear least squares in the time
   domain; each mode's residue matrix keeps the rank the data support (rank one for
   a classically damped mode with a well separated pole).
5. **Stochastic part** (:mod:`observer._noise`): process and output noise fitted to the
   output-error residual's spectrum, then the Kalman DARE gives ``K`` and the innovation
   covariance.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from ._model_fit import _modal_blocks
from ._noise import _stochastic
from ._order import _choose_order, _order_by_validation
from ._realisation import _best_realisation
from ._refinement import _refine_poles
from ._segments import _check_content, _validate
from ._subspace_data import _check_arguments, _horizon, _prepare, _Timer, _unscale
from ._subspace_step import _poles_from_gamma, _select_poles, _subspace
from ._threads import one_blas_thread
from .types import FloatArray, StateSpaceModel

__all__ = ["IdentificationResult", "n4sid"]

Weighting = Literal["N4SID", "MOESP", "CVA"]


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
        Bauer's criterion ``SVC(n)`` for ``n = 0, 1, ...``; the order is its minimiser
        unless ``order_reason`` says held-out validation chose it.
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
    residue_ranks: Literal["one", "data"] = "data",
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
        Model order ``n`` (the number of poles' states; residues above rank one add
        states, see ``residue_ranks``). When omitted it is chosen from the data by
        Bauer's singular value criterion on the CVA canonical correlations (consistent,
        BIC-like penalty), at most 60; when that criterion is lowest at no state with
        no saturated correlation to explain it, by simulation fit on held-out data
        (each segment's last third). ``order_reason`` names the criterion and gives
        its numbers.
    residue_ranks : {"data", "one"}
        ``"data"``: each mode's residue keeps the rank the data support, so close or
        repeated modes that one pole stands for become repeated blocks (more states than
        the order; ``steps`` says which and gives the numbers). A rank above one is kept
        when truncating it raises the least-squares residual by more than Schwarz's price
        in the residual's effective samples (coloured residuals count for fewer), and
        the ranks above one together must also raise the returned model's simulation
        fit by more than their parameters' price; else every residue is rank one.
        ``"one"``: every residue is truncated to rank one, so the model has exactly the
        order's number of states.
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
    dt = _check_arguments(dt_s, weighting, order, decimation, residue_ranks)
    us, ys = _validate(u, y)
    data_warnings = _check_content(us, ys)
    data = _prepare(us, ys, dt, decimation)
    timer.tick("prepare", 0.1)

    n_choice = _choose_order(data.ud, data.yd, 60) if order is None else None
    n, reason = int(order or 10), "given by the caller"
    if n_choice is not None:
        n, reason = n_choice[0], n_choice[1]
        # Bauer's criterion lowest at no state, none saturated: held-out validation
        val = (
            _order_by_validation(data, dt, weighting, enforce_stability, 60)
            if n_choice[5]
            else None
        )
        if val is not None:
            n, reason = val[0], f"{val[1]}; in place of {reason}"
        elif n_choice[5]:
            data_warnings.append(f"order=None is doubtful here: {reason}")
    i = _horizon(data, horizon, n, order)
    U, s = _subspace(data.ud, data.yd, i, weighting)
    n = min(n, i * data.p - 1)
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

    (A, B, C, D), res_segs, fit, steps = _best_realisation(
        data, variants, dt, rank_one=residue_ranks == "one"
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
