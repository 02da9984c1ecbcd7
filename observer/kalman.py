"""Steady-state Kalman gains and the paper's observer, batch and streaming.

The observer is the steady-state Kalman predictor in innovation form (Anderson & Moore
1979, Optimal Filtering, sec. 4.4, p. 105; Van Overschee & De Moor 1996, eq. 4.3, p. 76)::

    x^[k+1] = (A - K C) x^[k] + (B - K D) u[k] + K y[k]
    y^[k]   = C x^[k] + D u[k],     e[k] = y[k] - y^[k],     nis[k] = e[k]^T S^-1 e[k]

driven by the excitation ``u`` and the measurements ``y`` (the paper's LVDTs), with
outputs every state estimate and every output estimate. The gain comes from the
identified ``K`` or from the DARE, never from a time-varying covariance recursion (which
diverges on lightly damped 30-state plants: the textbook form reached 1e292).

:class:`KalmanObserver` is the facade over the exact block-lifting engines
(:mod:`observer._lifting`, dense; :mod:`observer._lifting_modal`, modal boundary states on
worker threads) and the process-wide thread settings they need (:mod:`observer._threads`).
"""

from __future__ import annotations

import os

import numpy as np
import scipy.linalg as la
from numpy.typing import ArrayLike

from . import _lifting as lifting
from . import _validation as check
from .errors import DimensionError, NotObservableError, NumericalError
from .types import FloatArray, KalmanGains, ObserverOutput, StateSpaceModel

__all__ = [
    "KalmanGains",
    "KalmanObserver",
    "ObserverOutput",
    "observer_system",
    "steady_state_kalman",
]


def _ro(x: ArrayLike) -> FloatArray:
    x = np.ascontiguousarray(x, dtype=np.float64)
    x.setflags(write=False)
    return x


def _observer_radius(A: FloatArray, K: FloatArray, C: FloatArray) -> float:
    if A.shape[0] == 0:
        return 0.0
    rho = float(np.max(np.abs(la.eigvals(A - K @ C))))
    if not rho < 1.0:
        raise NumericalError(
            f"A - K C has spectral radius {rho:.12g} >= 1: the observer would diverge"
        )
    return rho


def steady_state_kalman(
    model: StateSpaceModel,
    *,
    process_noise: ArrayLike | None = None,
    measurement_noise: ArrayLike | None = None,
    cross_covariance: ArrayLike | None = None,
) -> KalmanGains:
    """Steady-state Kalman predictor and filter gains.

    Parameters
    ----------
    model : StateSpaceModel
        The model. Without noise covariances its identified ``K`` and
        ``noise_covariance`` are used as they are.
    process_noise : (n, n) array_like, optional
        ``Q = cov(w)`` for ``x[k+1] = A x + B u + w``; give it with ``measurement_noise``.
    measurement_noise : (p, p) array_like, optional
        ``R = cov(v)`` for ``y = C x + D u + v``, positive definite.
    cross_covariance : (n, p) array_like, optional
        ``S = E[w v^T]``; default zero.

    Returns
    -------
    KalmanGains

    Notes
    -----
    With ``Q, R`` the DARE ``P = A P A^T + Q - (A P C^T + S)(C P C^T + R)^-1 (.)^T``
    (Anderson & Moore 1979, eq. 4.4.6, p. 105) is solved by
    ``scipy.linalg.solve_discrete_are`` and its residual checked; then
    ``K = (A P C^T + S) Sigma^-1``, ``L = P C^T Sigma^-1``, ``Sigma = C P C^T + R``.
    From an identified innovation model the state *is* the one-step prediction, so
    ``P = 0``, ``L = 0`` and ``Sigma`` is the identified innovation covariance.

    Raises
    ------
    DimensionError
        On missing or mis-shaped covariances (naming them), a non-PD ``R``.
    NotObservableError
        When the DARE has no stabilising solution (the model is not detectable).
    NumericalError
        When the DARE residual is large or ``A - K C`` is not stable.
    """
    if process_noise is None and measurement_noise is None:
        return _identified_gains(model)
    if process_noise is None or measurement_noise is None:
        which = "process_noise" if process_noise is None else "measurement_noise"
        raise DimensionError(f"{which} is missing: give both process_noise and measurement_noise")
    n, p = model.n_states, model.n_outputs
    Q = check.matrix("process_noise", process_noise, (n, n))
    R = check.matrix("measurement_noise", measurement_noise, (p, p))
    S = (
        np.zeros((n, p))
        if cross_covariance is None
        else check.matrix("cross_covariance", cross_covariance, (n, p))
    )
    check.positive_definite("measurement_noise", R)
    check.positive_semidefinite("process_noise", Q)
    return _dare_gains(model, Q, R, S)


def _identified_gains(model: StateSpaceModel) -> KalmanGains:
    """Gains of an identified innovation model: its own ``K``, ``P = 0``, ``L = 0``."""
    n, p = model.n_states, model.n_outputs
    if model.K is None or model.noise_covariance is None:
        missing = [
            k
            for k, v in (("K", model.K), ("noise_covariance", model.noise_covariance))
            if v is None
        ]
        raise DimensionError(
            f"the model has no {' and no '.join(missing)}: give process_noise and "
            "measurement_noise to solve the Riccati equation"
        )
    Sig = model.noise_covariance
    check.positive_definite("noise_covariance", Sig)
    K = model.K
    return KalmanGains(
        predictor_gain=_ro(K),
        filter_gain=_ro(np.zeros((n, p))),
        predicted_covariance=_ro(np.zeros((n, n))),
        filtered_covariance=_ro(np.zeros((n, n))),
        innovation_covariance=_ro(Sig),
        source="model",
        dare_residual=0.0,
        observer_spectral_radius=_observer_radius(model.A, K, model.C),
    )


def _dare_gains(model: StateSpaceModel, Q: FloatArray, R: FloatArray, S: FloatArray) -> KalmanGains:
    """Gains from the DARE for checked ``Q``, ``R``, ``S``, with the residual checked."""
    A, C = model.A, model.C
    try:
        P = la.solve_discrete_are(A.T, C.T, Q, R, s=S)
    except (la.LinAlgError, ValueError) as exc:
        raise NotObservableError(
            f"the Riccati equation has no stabilising solution ({exc}): is the model detectable?"
        ) from None
    P = 0.5 * (P + P.T)
    Sig = C @ P @ C.T + R
    Sig = 0.5 * (Sig + Sig.T)
    APC = A @ P @ C.T + S
    K = la.solve(Sig, APC.T, assume_a="pos").T
    res = A @ P @ A.T + Q - APC @ K.T - P
    scale = max(float(np.abs(P).max()), float(np.abs(Q).max()), 1e-300)
    residual = float(np.abs(res).max()) / scale
    if not np.isfinite(residual) or residual > 1e-8:
        raise NumericalError(f"the Riccati solution has a relative residual of {residual:.3g}")
    L = la.solve(Sig, (P @ C.T).T, assume_a="pos").T
    Pf = P - L @ Sig @ L.T
    return KalmanGains(
        predictor_gain=_ro(K),
        filter_gain=_ro(L),
        predicted_covariance=_ro(P),
        filtered_covariance=_ro(0.5 * (Pf + Pf.T)),
        innovation_covariance=_ro(Sig),
        source="dare",
        dare_residual=residual,
        observer_spectral_radius=_observer_radius(A, K, C),
    )


def _observer_matrices(
    model: StateSpaceModel, K: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    n, m, p = model.n_states, model.n_inputs, model.n_outputs
    F = model.A - K @ model.C
    G = np.hstack([model.B - K @ model.D, K])
    H = np.vstack([np.eye(n), model.C])
    J = np.zeros((n + p, m + p))
    J[n:, :m] = model.D
    return F, G, H, J


def observer_system(model: StateSpaceModel, gains: KalmanGains | None = None) -> StateSpaceModel:
    """Return the observer as a state-space model (for checks against other tools).

    Parameters
    ----------
    model : StateSpaceModel
        The plant model.
    gains : KalmanGains, optional
        Default :func:`steady_state_kalman` of the model.

    Returns
    -------
    StateSpaceModel
        ``A - K C``, ``[B - K D, K]``, ``[I; C]``, ``[[0, 0], [D, 0]]``: inputs
        ``u`` then ``y`` (``m + p``), outputs the ``n`` state estimates then the ``p``
        output estimates (for the paper's models 4 inputs and 33 outputs).
    """
    g = steady_state_kalman(model) if gains is None else gains
    F, G, H, J = _observer_matrices(model, g.predictor_gain)
    return StateSpaceModel(
        A=F,
        B=G,
        C=H,
        D=J,
        dt_s=model.dt_s,
        input_names=model.input_names + model.output_names,
        output_names=tuple(f"x{i}" for i in range(model.n_states))
        + tuple(f"{s}_hat" for s in model.output_names),
        name=f"observer of {model.name}" if model.name else "observer",
    )


class KalmanObserver:
    """The paper's steady-state observer: batch (:meth:`run`) and streaming (:meth:`update`).

    Parameters
    ----------
    model : StateSpaceModel
        The plant model (any coordinates; pass ``modal_form(model).model`` to estimate
        modal states).
    gains : KalmanGains, optional
        Precomputed gains; default :func:`steady_state_kalman` with the noise arguments.
    process_noise, measurement_noise, cross_covariance : array_like, optional
        Passed to :func:`steady_state_kalman`.
    x0 : (n,) array_like, optional
        Initial prediction ``x^[0]``; default zero.
    engine : {"auto", "modal", "dense"}
        How :meth:`run` evaluates the recursion (both exact to rounding): ``"dense"``
        two-level block lifting with dense powers of ``A - KC``; ``"modal"`` the same
        level-1 lifting with the block-boundary states in the eigenbasis of ``A - KC``
        (faster: about 3,500 instead of 8,200 flops per sample for the paper's size;
        refused when that basis has a condition number above ``1e4``); ``"auto"``
        (default) the modal engine up to 100 states when allowed, else dense.
    workers : int, optional
        Threads for a long :meth:`run` or :meth:`update` with the modal engine (at least
        ``observer._lifting.PARALLEL_MIN_SAMPLES`` samples): the chunks' zero-start
        boundary states and then their segments run on a shared pool. Such a long batch
        holds BLAS at one thread meanwhile, whatever the worker count (by threadpoolctl,
        when it runs more: set ``OPENBLAS_NUM_THREADS=1`` to spare that limit's library
        scan); with more than one worker the process's GIL switch interval is also
        shortened to ``observer._threads.GIL_SWITCH_INTERVAL_S`` meanwhile (and restored),
        or the workers run one after the other. Default ``min(2, os.cpu_count())``; 1 runs
        everything in the calling thread. The numbers do not depend on it beyond rounding.

    Notes
    -----
    :meth:`run` is pure (it neither reads nor changes the streaming state);
    :meth:`update` carries ``x^`` from one chunk to the next, so any split of the data
    into chunks gives the batch numbers (to rounding).
    """

    def __init__(
        self,
        model: StateSpaceModel,
        *,
        gains: KalmanGains | None = None,
        process_noise: ArrayLike | None = None,
        measurement_noise: ArrayLike | None = None,
        cross_covariance: ArrayLike | None = None,
        x0: ArrayLike | None = None,
        engine: str = "auto",
        workers: int | None = None,
    ) -> None:
        self.workers = (
            min(2, os.cpu_count() or 1)
            if workers is None
            else check.positive_integer("workers", workers)
        )
        check.choice("engine", engine, ("auto", "modal", "dense"))
        self.model = model
        self.gains = (
            steady_state_kalman(
                model,
                process_noise=process_noise,
                measurement_noise=measurement_noise,
                cross_covariance=cross_covariance,
            )
            if gains is None
            else gains
        )
        n, p = model.n_states, model.n_outputs
        if self.gains.predictor_gain.shape != (n, p):
            raise DimensionError(
                f"gains.predictor_gain has shape {self.gains.predictor_gain.shape}, "
                f"expected {(n, p)}"
            )
        F, G, H, J = _observer_matrices(model, self.gains.predictor_gain)
        self._engine = lifting.choose_engine(F, G, H, J, engine)
        Sig = self.gains.innovation_covariance
        try:
            Lc = la.cholesky(0.5 * (Sig + Sig.T), lower=True)
        except la.LinAlgError:
            raise DimensionError("innovation_covariance is not positive definite") from None
        Lw = la.solve_triangular(Lc, np.eye(p), lower=True)
        self._whiten = Lw  # Lw e: entries whose squares sum to the NIS, e^T S^-1 e
        self._x0 = self._initial(x0)
        self._x = self._x0.copy()

    def _initial(self, x0: ArrayLike | None) -> FloatArray:
        n = self.model.n_states
        return np.zeros(n) if x0 is None else check.vector("x0", x0, n)

    @property
    def state(self) -> FloatArray:
        """Current streaming prediction ``x^`` (a copy), shape ``(n,)``."""
        return self._x.copy()

    def reset(self, x0: ArrayLike | None = None) -> None:
        """Restart the streaming state at ``x0`` (default: the constructor's ``x0``)."""
        self._x = self._x0.copy() if x0 is None else self._initial(x0)

    def run(
        self,
        u: ArrayLike | None,
        y: ArrayLike,
        *,
        x0: ArrayLike | None = None,
        out: np.ndarray | None = None,
    ) -> ObserverOutput:
        """Run the observer over whole arrays.

        Parameters
        ----------
        u : (m, N) array_like or None
            Excitation inputs (1-D for one input; None for a model without inputs).
        y : (p, N) array_like
            Measurements (1-D for one output).
        x0 : (n,) array_like, optional
            Initial prediction; default the constructor's ``x0``.
        out : (N, n + p) float64 ndarray, optional
            A C-contiguous, writeable buffer for the state and output estimates, sample
            by sample (row ``k`` is ``[x^[k], y^[k]]``), not overlapping ``u`` or ``y``.
            The result's ``states`` and ``outputs`` are then views of it, so a caller
            that runs block after block (a server worker) can reuse one buffer instead
            of a fresh 24 MB one per 90,000 samples; its previous contents are
            overwritten. Default: a new buffer per call.

        Returns
        -------
        ObserverOutput

        Raises
        ------
        DimensionError
            On wrong shapes, mismatched lengths or non-finite samples; on an ``out`` of
            the wrong shape or dtype, not C-contiguous, read-only, or sharing memory
            with the signals.
        """
        start = self._x0 if x0 is None else self._initial(x0)
        return self._step(u, y, start, out)

    def update(
        self, u_chunk: ArrayLike | None, y_chunk: ArrayLike, *, out: np.ndarray | None = None
    ) -> ObserverOutput:
        """Process the next chunk of a stream, carrying the state across calls.

        Parameters and result as :meth:`run` (``out`` sized for the chunk); chunks may
        have any length, including 1.
        """
        res = self._step(u_chunk, y_chunk, self._x, out)
        self._x = res.final_state.copy()
        return res

    def _step(
        self, u: ArrayLike | None, y: ArrayLike, x0: FloatArray, out: np.ndarray | None = None
    ) -> ObserverOutput:
        model = self.model
        n, m, p = model.n_states, model.n_inputs, model.n_outputs
        Y = check.signals("y", y, p)
        N = Y.shape[1]
        U = check.signals("u", u, m, N)
        q = n + p
        buf = np.empty((N, q)) if out is None else check.out_buffer(out, (N, q), (U, Y))
        res, x_next, E, nis = lifting.run(self._engine, U, Y, x0, self._whiten, self.workers, buf)
        return ObserverOutput(
            states=res[:, :n].T,
            outputs=res[:, n : n + p].T,
            innovations=E,
            nis=nis,
            final_state=x_next,
        )
