"""Steady-state Kalman gains and the paper's observer, batch and streaming.

The observer is the steady-state Kalman predictor in innovation form (Anderson & Moore
1979, Optimal Filtering, sec. 4.4, p. 105; Van Overschee & De Moor 1996, eq. 4.3, p. 76)::

    x^[k+1] = (A - K C) x^[k] + (B - K D) u[k] + K y[k]
    y^[k]   = C x^[k] + D u[k],     e[k] = y[k] - y^[k],     nis[k] = e[k]^T S^-1 e[k]

driven by the excitation ``u`` and the measurements ``y`` (the paper's LVDTs), with
outputs every state estimate and every output estimate. The gain comes from the
identified ``K`` or from the DARE, never from a time-varying covariance recursion (which
diverges on lightly damped 30-state plants: the textbook form reached 1e292).

Speed: the recursion is evaluated exactly by *block lifting* (Khargonekar, Poolla &
Tannenbaum 1985, IEEE TAC 30, p. 1088; the lifted state is a sample every ``L1``
steps): ``L1`` outputs of a block are one row of a GEMM over the block's boundary state
and its ``L1`` inputs, the boundary states at a stride of ``L1`` come from a second
lifting over ``L2`` blocks, and only one ``n x n`` step per ``L1 * L2`` samples is left to
Python. Every term is a product of powers of ``A - KC``, so the result equals the plain
recursion to rounding (tested to 1e-12 relative). When ``A - KC`` has a well-conditioned
eigenbasis the boundary states are carried in modal coordinates instead (one complex
first-order recursion per mode), which removes the ``n x n`` products of the second level:
the super-block drives are one GEMM from the inputs, their recursion one ``lfilter`` per
mode, and the per-block states ``L2 - 1`` elementwise first-order steps over a whole
segment of the batch at once (position-major, so every step is one numpy call over
thousands of values), whose outputs then come from a short level-1 lifting (``L1 = 4``
samples per GEMM row: fewer zero products in the block-Toeplitz input part than longer
blocks), in cache-sized GEMM tiles. Chunks of the batch are independent given their
start states (linearity: a zero-start pass, then the start state's free response), so
long batches run on two worker threads: zero-start passes in parallel, one first-order
step per chunk and mode, then the segments in parallel, each thread taking the next.
"""

from __future__ import annotations

import contextlib
import functools
import itertools
import os
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import scipy.linalg as la
import scipy.signal as sig
from numpy.typing import ArrayLike

try:
    from threadpoolctl import ThreadpoolController
except ImportError:  # pragma: no cover - threadpoolctl absent
    ThreadpoolController = None

from ._blas import one_blas_thread
from .errors import DimensionError, NotObservableError, NumericalError
from .types import FloatArray, StateSpaceModel, as_matrix

__all__ = [
    "KalmanGains",
    "KalmanObserver",
    "ObserverOutput",
    "observer_system",
    "steady_state_kalman",
]


@dataclass(frozen=True)
class KalmanGains:
    """Steady-state Kalman gains of a model.

    Attributes
    ----------
    predictor_gain : (n, p) array
        ``K`` of the innovation form, ``x^[k+1|k] = A x^[k|k-1] + B u + K e``.
    filter_gain : (n, p) array
        ``L`` with ``x^[k|k] = x^[k|k-1] + L e[k]``, ``L = P C^T S^-1``.
    predicted_covariance : (n, n) array
        ``P``, the covariance of ``x - x^[k|k-1]`` (the DARE solution).
    filtered_covariance : (n, n) array
        Covariance of ``x - x^[k|k]``, ``P - L S L^T``.
    innovation_covariance : (p, p) array
        ``S = C P C^T + R``, the covariance of ``e``; normalises the NIS.
    source : str
        ``"model"`` (the model's identified ``K`` and innovation covariance) or ``"dare"``.
    dare_residual : float
        Largest DARE residual relative to the scale of ``P`` and ``Q`` (0 for ``"model"``).
    observer_spectral_radius : float
        ``max |eig(A - K C)|``, below 1.
    """

    predictor_gain: FloatArray
    filter_gain: FloatArray
    predicted_covariance: FloatArray
    filtered_covariance: FloatArray
    innovation_covariance: FloatArray
    source: str
    dare_residual: float
    observer_spectral_radius: float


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


def _require_pd(name: str, M: FloatArray) -> None:
    if not np.allclose(M, M.T, rtol=1e-8, atol=1e-12 * max(1.0, float(np.abs(M).max()))):
        raise DimensionError(f"{name} is not symmetric")
    try:
        la.cholesky(0.5 * (M + M.T), lower=True)
    except la.LinAlgError:
        raise DimensionError(f"{name} is not positive definite") from None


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
    A, C = model.A, model.C
    n, p = model.n_states, model.n_outputs
    if process_noise is None and measurement_noise is None:
        missing = [
            k
            for k, v in (("K", model.K), ("noise_covariance", model.noise_covariance))
            if v is None
        ]
        if missing or model.K is None or model.noise_covariance is None:
            raise DimensionError(
                f"the model has no {' and no '.join(missing)}: give process_noise and "
                "measurement_noise to solve the Riccati equation"
            )
        Sig = model.noise_covariance
        _require_pd("noise_covariance", Sig)
        K = model.K
        return KalmanGains(
            predictor_gain=_ro(K),
            filter_gain=_ro(np.zeros((n, p))),
            predicted_covariance=_ro(np.zeros((n, n))),
            filtered_covariance=_ro(np.zeros((n, n))),
            innovation_covariance=_ro(Sig),
            source="model",
            dare_residual=0.0,
            observer_spectral_radius=_observer_radius(A, K, C),
        )
    if process_noise is None or measurement_noise is None:
        which = "process_noise" if process_noise is None else "measurement_noise"
        raise DimensionError(f"{which} is missing: give both process_noise and measurement_noise")
    Q = as_matrix("process_noise", process_noise, (n, n))
    R = as_matrix("measurement_noise", measurement_noise, (p, p))
    S = (
        np.zeros((n, p))
        if cross_covariance is None
        else as_matrix("cross_covariance", cross_covariance, (n, p))
    )
    _require_pd("measurement_noise", R)
    if not np.allclose(Q, Q.T, rtol=1e-8, atol=1e-12 * max(1.0, float(np.abs(Q).max()))):
        raise DimensionError("process_noise is not symmetric")
    qmin = float(la.eigvalsh(0.5 * (Q + Q.T))[0]) if n else 0.0
    if qmin < -1e-10 * max(1.0, float(np.abs(Q).max())):
        raise DimensionError(f"process_noise is not positive semi-definite (eigenvalue {qmin:.3g})")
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


@dataclass(frozen=True)
class ObserverOutput:
    """What the observer produces for a stretch of samples.

    Attributes
    ----------
    states : (n, N) array
        One-step predictions ``x^[k|k-1]`` of every state, in the model's coordinates.
    outputs : (p, N) array
        Output estimates ``y^[k] = C x^[k] + D u[k]``.
    innovations : (p, N) array
        ``e[k] = y[k] - y^[k]``.
    nis : (N,) array
        Normalised innovation squared ``e^T S^-1 e`` (chi-square with ``p`` degrees of
        freedom when the model is right).
    final_state : (n,) array
        ``x^[N]``, the prediction for the sample after the last one.

    Notes
    -----
    ``states`` and ``outputs`` are transposed views of one sample-major ``(N, n + p)``
    buffer (the layout the lifted GEMMs write without a transposing copy; use
    ``np.ascontiguousarray`` where row-contiguous memory matters); ``innovations`` is
    C-contiguous.
    """

    states: FloatArray
    outputs: FloatArray
    innovations: FloatArray
    nis: FloatArray
    final_state: FloatArray


def _powers(F: FloatArray, k: int) -> list[FloatArray]:
    out = [np.eye(F.shape[0])]
    for _ in range(k):
        out.append(F @ out[-1])
    return out


class _LiftedEngine:
    """Exact evaluation of ``x[k+1] = F x + G v``, ``o[k] = H x + J v`` by two-level lifting."""

    def __init__(
        self, F: FloatArray, G: FloatArray, H: FloatArray, J: FloatArray, L1: int, L2: int
    ) -> None:
        n, mt = G.shape
        q = H.shape[0]
        M = L1 * L2
        self.n, self.mt, self.q, self.L1, self.L2 = n, mt, q, L1, L2
        Fp = _powers(F, M)
        self.FT, self.GT, self.HT, self.JT = F.T.copy(), G.T.copy(), H.T.copy(), J.T.copy()
        HG = [H @ Fp[j] @ G for j in range(L1)]
        # level 1: row [x_b, v_b0 .. v_b(L1-1)] -> outputs (o, j) of the block
        W1 = np.zeros((n + mt * L1, L1, q))
        for j in range(L1):
            W1[:n, j, :] = (H @ Fp[j]).T
            for i in range(j):
                W1[n + i * mt : n + (i + 1) * mt, j, :] = HG[j - 1 - i].T
            W1[n + j * mt : n + (j + 1) * mt, j, :] += J.T
        self.W1 = W1.reshape(n + mt * L1, L1 * q)
        self.Gam1T = np.vstack([(Fp[L1 - 1 - i] @ G).T for i in range(L1)])
        self.FL1T = Fp[L1].T.copy()
        # level 2: row [s_B, v over M samples] -> boundary states of its L2 level-1 blocks
        FG = [Fp[j] @ G for j in range(M)]
        W2 = np.zeros((n + mt * M, L2, n))
        for j in range(L2):
            W2[:n, j, :] = Fp[j * L1].T
            for i in range(j * L1):
                W2[n + i * mt : n + (i + 1) * mt, j, :] = FG[j * L1 - 1 - i].T
        self.W2 = W2.reshape(n + mt * M, L2 * n)
        self.GamT = np.vstack([FG[M - 1 - i].T for i in range(M)])
        self.FMT = Fp[M].T.copy()

    def _level1(self, Y: FloatArray, out: FloatArray) -> None:
        """Rows ``Y`` = [boundary state, L1 inputs] -> ``out`` (len(Y) * L1, q), C-contiguous."""
        np.matmul(Y, self.W1, out=out.reshape(Y.shape[0], self.L1 * self.q))

    def run(
        self, V: FloatArray, x0: FloatArray, out: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """``V`` (N, mt) C-contiguous, ``x0`` (n,) -> outputs (N, q), next state (n,).

        ``out``, when given, is the C-contiguous (N, q) array written and returned.
        """
        n, mt, q, L1, L2 = self.n, self.mt, self.q, self.L1, self.L2
        M = L1 * L2
        N = V.shape[0]
        if out is None:
            out = np.empty((N, q))
        x = np.array(x0, dtype=np.float64)
        nB = N // M
        pos = 0
        if nB:
            VB = V[: nB * M].reshape(nB, mt * M)
            h = VB @ self.GamT
            Z = np.empty((nB, n + mt * M))
            Z[:, n:] = VB
            FMT = self.FMT
            for b in range(nB):
                Z[b, :n] = x
                x = x @ FMT + h[b]
            Y = np.empty((nB * L2, n + mt * L1))
            Y[:, :n] = (Z @ self.W2).reshape(nB * L2, n)
            Y[:, n:] = V[: nB * M].reshape(nB * L2, mt * L1)
            self._level1(Y, out[: nB * M])
            pos = nB * M
        nb1 = (N - pos) // L1
        if nb1:
            Vr = V[pos : pos + nb1 * L1].reshape(nb1, mt * L1)
            g = Vr @ self.Gam1T
            Y = np.empty((nb1, n + mt * L1))
            Y[:, n:] = Vr
            for b in range(nb1):
                Y[b, :n] = x
                x = x @ self.FL1T + g[b]
            self._level1(Y, out[pos : pos + nb1 * L1])
            pos += nb1 * L1
        if pos < N:
            Vt = V[pos:]
            X = np.empty((N - pos, n))
            gv = Vt @ self.GT
            for k in range(N - pos):
                X[k] = x
                x = x @ self.FT + gv[k]
            out[pos:] = X @ self.HT + Vt @ self.JT
        return out, x


class _ModalEngine:
    """The same recursion with the block-boundary states in the eigenbasis of ``F``.

    Level 1 is the dense lifted GEMM of :class:`_LiftedEngine`, but fed with the modal
    coordinates ``c`` (``x = Re(W_h c)``, one complex coordinate per real pole or pole
    pair), so the boundary states at a stride of ``L1`` cost ``O(n)`` per block instead of
    ``O(n^2)``: ``c[b+1] = mu c[b] + h[b]`` with ``mu = lambda^L1`` runs elementwise over
    the ``L2`` blocks of every super-block at once, from super-block start states given
    by one first-order ``lfilter`` per mode. Used only when the eigenvector basis is well
    conditioned (the rounding error grows with its condition number); the tail (under one
    super-block) falls back to the dense engine.
    """

    def __init__(
        self,
        F: FloatArray,
        G: FloatArray,
        H: FloatArray,
        J: FloatArray,
        lam: np.ndarray,
        Wh: np.ndarray,
        Wih: np.ndarray,
        L1: int,
        L2: int,
        dense: _LiftedEngine,
    ) -> None:
        n, mt = G.shape
        q = H.shape[0]
        r = lam.size
        self.n, self.mt, self.q, self.r, self.L1, self.L2 = n, mt, q, r, L1, L2
        self.dense = dense
        self.Wh, self.Wih = Wh, Wih
        WG = Wih @ G  # (r, mt) complex: modal drive of each input
        lp = lam[:, None] ** np.arange(max(L1, L2) + 1)[None, :]  # (r, .) powers
        # level 1 rows: [Re c_0, Im c_0, ..., v_b0 .. v_b(L1-1)] -> outputs (o, j)
        W1 = np.zeros((2 * r + mt * L1, L1, q))
        HW = H @ Wh  # (q, r)
        Fp = _powers(F, L1)
        for j in range(L1):
            M = HW * lp[None, :, j]  # H F^j W_h = H W_h Lambda^j
            W1[0 : 2 * r : 2, j, :] = M.real.T
            W1[1 : 2 * r : 2, j, :] = -M.imag.T
            for i in range(j):
                W1[2 * r + i * mt : 2 * r + (i + 1) * mt, j, :] = (H @ Fp[j - 1 - i] @ G).T
            W1[2 * r + j * mt : 2 * r + (j + 1) * mt, j, :] += J.T
        W1 = W1.reshape(2 * r + mt * L1, L1 * q)
        # the GEMM rows' last inputs reach the outputs only through J = [[0, 0], [D, 0]]:
        # the measurements' always drop out, the excitation's too when D = 0 (8 % of the
        # GEMM for the paper's size); the block drives below still use every input
        # and a block's first positions do not see its later inputs at all (the input part
        # is block-Toeplitz, lower triangular): the first half of the positions is one GEMM
        # over the rows it uses, the second half another (9 % fewer products, 5 % faster
        # than one GEMM; four narrow GEMMs gained less)
        self.halves: list[tuple[int, int, FloatArray]] = []  # (first column, rows, weights)
        h = (L1 // 2) * q
        for c0, c1 in ((0, h), (h, L1 * q)):
            nz = np.flatnonzero(np.any(W1[:, c0:c1] != 0.0, axis=1))
            rows = int(nz[-1]) + 1 if nz.size else 1
            self.halves.append((c0, rows, np.ascontiguousarray(W1[:rows, c0:c1])))
        # drive of a level-1 block: h_b = sum_i lambda^(L1-1-i) WG v_(b,i), as interleaved re/im
        Ph = np.zeros((mt * L1, r), dtype=np.complex128)
        for i in range(L1):
            Ph[i * mt : (i + 1) * mt, :] = (WG * lp[:, L1 - 1 - i : L1 - i]).T
        self.Ph = np.empty((mt * L1, 2 * r))
        self.Ph[:, 0::2], self.Ph[:, 1::2] = Ph.real, Ph.imag
        # drive of a super-block: sum_k lambda^(L1 L2-1-k) WG v_k over its L1 L2 samples
        M = L1 * L2
        lpM = lam[:, None] ** np.arange(M)[None, ::-1]  # (r, M): lambda^(M-1-k)
        Pe = (WG[:, None, :] * lpM[:, :, None]).reshape(r, M * mt).T  # (M mt, r)
        Per = np.empty((M * mt, 2 * r))
        Per[:, 0::2], Per[:, 1::2] = Pe.real, Pe.imag
        self.Pe = [np.ascontiguousarray(Per[c::mt]) for c in range(mt)]  # (M, 2r) each
        mu = lam**L1
        self.S = TILE_SUPERBLOCKS
        self.SEG = SEGMENT_TILES * TILE_SUPERBLOCKS
        # mu tiled over a whole segment row: a broadcast operand halves numpy's complex
        # multiply speed (its SIMD loop wants every operand contiguous)
        self.mu_seg = np.ascontiguousarray(np.broadcast_to(mu, (self.SEG, r)))
        self.nu = mu**L2  # per mode: the step from one super-block start to the next
        nu_pow = np.ones((self.SEG, r), dtype=np.complex128)  # nu^s, s < SEG
        nu_pow[1:] = self.nu
        self.nu_pow = np.cumprod(nu_pow, axis=0)
        self.nu_SEG = self.nu_pow[-1] * self.nu  # nu^SEG: one segment start to the next
        self._local_buffers = threading.local()

    def _local(self, chans: Sequence[FloatArray], a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Super-block start states of a chunk started from zero (phase 1).

        Samples ``a:b`` (whole super-blocks) of the ``mt`` input channels -> ``c_sup``
        (nB, r) complex, the modal state at each super-block start with the chunk
        started from zero, and ``c_end`` (r,), that state after the chunk.
        """
        r, M = self.r, self.L1 * self.L2
        nB = (b - a) // M
        acc = chans[0][a:b].reshape(nB, M) @ self.Pe[0]
        for ch, Pe in zip(chans[1:], self.Pe[1:], strict=True):
            acc += ch[a:b].reshape(nB, M) @ Pe
        e = acc.view(np.complex128).T  # (r, nB)
        c_sup = np.zeros((nB, r), dtype=np.complex128)
        c_end = np.empty(r, dtype=np.complex128)
        for k in range(r):  # c[b + 1] = nu c[b] + e[b] per mode
            yk = sig.lfilter([1.0], [1.0, -self.nu[k]], e[k])
            c_sup[1:, k] = yk[:-1]
            c_end[k] = yk[-1]
        return c_sup, c_end

    def _buffers(self) -> tuple[FloatArray, FloatArray, np.ndarray, FloatArray]:
        """Return the calling thread's segment buffers (kept across calls).

        GEMM rows, block drives, one step's product, and the inputs interleaved.
        """
        buf: tuple[FloatArray, FloatArray, np.ndarray, FloatArray] | None = getattr(
            self._local_buffers, "seg", None
        )
        if buf is None:
            SEG, L2, r = self.SEG, self.L2, self.r
            buf = (
                np.empty((L2, SEG, 2 * r + self.mt * self.L1)),
                np.empty((L2, SEG, 2 * r)),
                np.empty((SEG, r), dtype=np.complex128),
                np.empty((SEG * self.L1 * L2, self.mt)),
            )
            self._local_buffers.seg = buf
        return buf

    def _prep(
        self,
        buf: tuple[FloatArray, FloatArray, np.ndarray, FloatArray],
        chans: Sequence[FloatArray],
        c_sup: np.ndarray,
        c_start: np.ndarray,
        t0: int,
    ) -> None:
        """Fill a segment's GEMM rows: its inputs and block-boundary states (see :meth:`_emit`)."""
        mt, r, L1, L2, SEG = self.mt, self.r, self.L1, self.L2, self.SEG
        k = c_sup.shape[0]
        M = L1 * L2
        Y, hcb, tmp, Vt_all = buf
        K = Y.shape[2]
        # the segment's inputs interleaved sample-major (long strided copies), then one
        # gather of whole blocks (L1 mt contiguous values each) into the GEMM rows: a
        # direct gather from the channels moves runs of only L1 values
        Vt = Vt_all[: k * M]
        for c, ch in enumerate(chans):
            Vt[:, c] = ch[t0 : t0 + k * M]
        Y[:, :k, 2 * r :] = Vt.reshape(k, L2, L1 * mt).transpose(1, 0, 2)
        if k == SEG:  # one (L2 SEG, L1 mt) matrix
            np.matmul(Y.reshape(L2 * SEG, K)[:, 2 * r :], self.Ph, out=hcb.reshape(L2 * SEG, -1))
        else:
            np.matmul(Y[:, :k, 2 * r :], self.Ph, out=hcb[:, :k])
        hc = hcb[:, :k].view(np.complex128)  # (L2, k, r)
        # c[j + 1] = mu c[j] + h[j] in every super-block of the segment at once, written
        # straight into the GEMM rows (interleaved Re, Im): each step is two numpy calls
        # over the whole segment (thousands of values, the GIL released in the loop)
        Yc = Y[:, :k, : 2 * r].view(np.complex128)  # (L2, k, r)
        tk, muk = tmp[:k], self.mu_seg[:k]
        np.multiply(self.nu_pow[:k], c_start, out=tk)
        np.add(tk, c_sup, out=Yc[0])
        for j in range(L2 - 1):
            np.multiply(Yc[j], muk, out=tk)
            np.add(tk, hc[j], out=Yc[j + 1])

    def _gemm(
        self,
        buf: tuple[FloatArray, FloatArray, np.ndarray, FloatArray],
        out: FloatArray,
        post: Callable[[FloatArray, int], None] | None,
        t0: int,
    ) -> None:
        """Compute a prepared segment's outputs tile by tile, each followed by ``post``.

        Per tile of ``S`` super-blocks, two batched matmuls (the first and the second half
        of each block's positions, over the rows each uses; one GEMM per block position
        ``j``, writing rows ``j, j + L2, ...`` in place), then ``post`` while its rows are in
        cache.
        """
        M, S = self.L1 * self.L2, self.S
        k = out.shape[0] // M
        Y = buf[0]
        for s0 in range(0, k, S):
            s1 = min(k, s0 + S)
            rows = out[s0 * M : s1 * M]
            dst = rows.reshape(s1 - s0, self.L2, self.L1 * self.q).transpose(1, 0, 2)
            for c0, K, W in self.halves:
                np.matmul(Y[:, s0:s1, :K], W, out=dst[:, :, c0 : c0 + W.shape[1]])
            if post is not None:
                post(rows, t0 + s0 * M)

    def _emit(
        self,
        chans: Sequence[FloatArray],
        c_sup: np.ndarray,
        c_start: np.ndarray,
        out: FloatArray,
        post: Callable[[FloatArray, int], None] | None,
        t0: int,
    ) -> None:
        """One segment: boundary states from the true super-block starts, then the outputs.

        ``c_sup`` (k, r) are the zero-start states at the segment's ``k <= SEG``
        super-block starts and ``c_start`` (r,) the true state at the first of them (the
        free response ``nu^s c_start`` is added here); ``out`` is the segment's ``k L1 L2``
        output rows, from sample ``t0`` of the channels. The blocks' inputs go into the
        GEMM rows, their drives ``h`` come from one GEMM, the block-boundary states from
        ``L2 - 1`` first-order steps over the whole segment, and the outputs from the
        GEMM tiles of :meth:`_gemm`.
        """
        buf = self._buffers()
        self._prep(buf, chans, c_sup, c_start, t0)
        self._gemm(buf, out, post, t0)

    def run(
        self,
        chans: Sequence[FloatArray],
        x0: FloatArray,
        post: Callable[[FloatArray, int], None] | None = None,
        workers: int = 1,
        out: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """``mt`` contiguous (N,) input channels, ``x0`` (n,) -> outputs (N, q), state (n,).

        The modal part is cut into chunks of whole super-blocks; each chunk's boundary
        states are first computed from a zero start (independent, so in parallel), the
        chunk start states then follow by one first-order step per chunk and mode, and
        finally every segment of ``SEG`` super-blocks adds its chunk start's free
        response and runs its GEMMs (the segments in parallel again, each as soon as the
        chunks up to its own are through phase 1, taken one by one by :func:`_run_tasks`,
        so the work stays balanced when a helper thread starts late or is held by another
        process). ``post(out_rows, first_row)`` is called on each finished stretch of
        output rows (from the worker threads when ``workers > 1``).
        """
        q, L1, L2 = self.q, self.L1, self.L2
        N = chans[0].shape[0]
        M = L1 * L2
        nB = N // M
        if nB < 2:
            out, x = self.dense.run(np.stack(chans, axis=1), x0, out)
            if post is not None:
                post(out, 0)
            return out, x
        n_chunks = max(1, min(workers * CHUNKS_PER_WORKER, nB // MIN_CHUNK_SUPERBLOCKS))
        edges = [(nB * i // n_chunks) * M for i in range(n_chunks + 1)]
        spans = [(a, b) for a, b in itertools.pairwise(edges) if b > a]
        if out is None:
            out = np.empty((N, q))
        pool = _pool(workers) if len(spans) > 1 else None
        SEG, n_chunks = self.SEG, len(spans)
        local: list[tuple[np.ndarray, np.ndarray]] = []  # per chunk: (c_sup, c_end)
        local.extend([(np.empty(0), np.empty(0))] * n_chunks)

        starts: dict[int, np.ndarray] = {}  # memo (a race only computes one twice)

        def start(k: int) -> np.ndarray:
            """Return the true modal state at chunk ``k``'s start (phase 1 of chunks < k done)."""
            c = starts.get(k)
            if c is None:
                c = self.Wih @ x0
                for (a, b), (_, c_end) in zip(spans[:k], local[:k], strict=True):
                    c = self.nu ** ((b - a) // M) * c + c_end
                starts[k] = c
            return c

        def phase1(k: int) -> None:
            local[k] = self._local(chans, *spans[k])

        def segment(k: int, i: int) -> None:
            a, b = spans[k]
            b0 = i * SEG
            kk = min(SEG, (b - a) // M - b0)
            t0 = a + b0 * M
            c0 = start(k) * self.nu_SEG**i  # the chunk start's free response here
            self._emit(chans, local[k][0][b0 : b0 + kk], c0, out[t0 : t0 + kk * M], post, t0)

        # phase 1 of every chunk, then its segments as soon as the chunks up to it are done
        # (a chunk's segments need its zero-start states and the ends of the chunks before
        # it); either thread takes the first ready task, so one that the OS holds back
        # only costs its share
        tasks: list[Callable[[], None]] = [functools.partial(phase1, k) for k in range(n_chunks)]
        deps: list[tuple[int, ...]] = [()] * n_chunks
        for k, (a, b) in enumerate(spans):
            for i in range(-(-(b - a) // (M * SEG))):
                tasks.append(functools.partial(segment, k, i))
                deps.append(tuple(range(k + 1)))
        _run_tasks(pool, workers, tasks, deps)
        c = start(n_chunks)
        x = np.real(self.Wh @ c)
        if nB * M < N:
            V = np.stack([ch[nB * M :] for ch in chans], axis=1)
            _, x = self.dense.run(V, x, out[nB * M :])
            if post is not None:
                post(out[nB * M :], nB * M)
        return out, x


#: Chunks per worker thread in :meth:`_ModalEngine.run` (1 measured best of 1, 2, 4) and
#: the fewest super-blocks in a chunk (so small runs stay in one chunk).
CHUNKS_PER_WORKER, MIN_CHUNK_SUPERBLOCKS = 1, 64

#: Super-blocks per GEMM tile in :meth:`_ModalEngine._gemm` (its outputs, 1 MB for the
#: paper's size, stay in cache for ``post``).
TILE_SUPERBLOCKS = 64

#: GEMM tiles per segment of :meth:`_ModalEngine._emit`, the unit of work of a thread:
#: the block-boundary steps run over a whole segment at once (numpy calls over thousands
#: of values, which release the GIL, where per-tile calls held it: two threads on
#: per-tile steps ran slower than one), small enough for the rows to stay in cache.
SEGMENT_TILES = 4

_POOL: ThreadPoolExecutor | None = None


def _run_tasks(
    pool: ThreadPoolExecutor | None,
    workers: int,
    tasks: Sequence[Callable[[], None]],
    deps: Sequence[tuple[int, ...]],
) -> None:
    """Run every task once, each after the tasks it depends on, on the caller and helpers.

    ``deps[i]`` are the indices of the tasks that must finish before task ``i`` starts,
    all below ``i`` (so list order is a valid serial order). The calling thread works
    alongside ``workers - 1`` helpers from ``pool``; each takes the first ready task in
    list order, so nobody waits at a phase barrier while there is ready work, and the
    caller never idles behind a helper that the OS has not scheduled yet (on a shared
    machine a woken thread can wait a time slice behind another process): helpers that
    have not started when the work is gone are cancelled, and at worst the caller does
    everything itself.
    The first exception raised by any task stops the others from taking new tasks and is
    re-raised here, after every running helper has finished its task.
    """
    n = len(tasks)
    if pool is None or n < 2 or workers < 2:
        for t in tasks:  # list order respects deps (each task only depends on earlier ones)
            t()
        return
    done, taken, first = [False] * n, [False] * n, [0]
    errors: list[BaseException] = []
    cond = threading.Condition()

    def work() -> None:
        while True:
            with cond:
                while True:
                    if errors:
                        return
                    while first[0] < n and taken[first[0]]:
                        first[0] += 1  # everything before it is taken
                    if first[0] == n:
                        return
                    k = next(
                        (
                            i
                            for i in range(first[0], n)
                            if not taken[i] and all(done[d] for d in deps[i])
                        ),
                        -1,
                    )
                    if k >= 0:
                        taken[k] = True
                        break
                    cond.wait()
            try:
                tasks[k]()
            except BaseException as exc:
                with cond:
                    errors.append(exc)
                    cond.notify_all()
                return
            with cond:
                done[k] = True
                cond.notify_all()

    helpers = [pool.submit(work) for _ in range(min(workers, n) - 1)]
    try:
        work()
    finally:  # no helper left running on our buffers, also when the caller's task raised
        for h in helpers:
            if not h.cancel():
                h.exception()  # running: wait for it to finish its task
    if errors:
        raise errors[0]


def _pool(workers: int) -> ThreadPoolExecutor | None:
    """Return the shared worker pool (created on first use), or None for one worker."""
    global _POOL
    if workers <= 1:
        return None
    if _POOL is None or _POOL._max_workers < workers:
        _POOL = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="modescope-kalman")
    return _POOL


_BLAS_PROBE: dict[str, Any] = {"modules": -1, "controller": None}
_BLAS_PROBE_LOCK = threading.Lock()


def _blas_needs_limit() -> bool:
    """Whether some loaded BLAS runs more than one thread (so the workers must limit it).

    Building a ``threadpoolctl.ThreadpoolController`` scans every loaded shared library
    (5-8 ms here, a third of a batch), so the scan is cached and repeated only when
    ``sys.modules`` has grown (a new BLAS arrives with the extension that loads it);
    reading the thread counts from the cached controller is a microsecond. With BLAS
    already at one thread (``OPENBLAS_NUM_THREADS=1``, or another caller holding the
    shared limit) the workers skip :func:`observer._blas.one_blas_thread`. A limit
    another caller releases meanwhile only costs speed (BLAS threads compete with the
    workers), never numbers.
    """
    if ThreadpoolController is None:  # pragma: no cover - threadpoolctl absent
        return False
    with _BLAS_PROBE_LOCK:
        n_mod = len(sys.modules)
        ctl = _BLAS_PROBE["controller"]
        if ctl is None or _BLAS_PROBE["modules"] != n_mod:
            ctl = ThreadpoolController().select(user_api="blas")
            _BLAS_PROBE["controller"], _BLAS_PROBE["modules"] = ctl, n_mod
    return any(lib.num_threads > 1 for lib in ctl.lib_controllers)


#: GIL switch interval (s) while a multi-worker batch runs: the caller's numpy calls on
#: small slabs release and retake the GIL every microsecond or so, and a worker coming
#: back from a BLAS call (GIL released) lost every race for it until the default 5 ms
#: interval forced a switch: two workers ran one after the other (wall = CPU time,
#: 12.5 ms for 90k samples); at 0.1 ms they overlap (7.5 ms wall, 13.5 ms CPU). 0.5 ms
#: gave nothing, 0.02 ms nothing either (switching for its own sake).
GIL_SWITCH_INTERVAL_S = 1e-4

_SWITCH_LOCK = threading.Lock()
_SWITCH: dict[str, Any] = {"depth": 0, "saved": None}


@contextlib.contextmanager
def _short_gil_switch(active: bool) -> Iterator[None]:
    """Shorten ``sys.getswitchinterval()`` for the block (process-wide, depth-counted).

    Overlapping callers share it like the BLAS limit: the first to enter saves the
    interval, the last to leave restores it; an interval already at or below
    :data:`GIL_SWITCH_INTERVAL_S` is left alone.
    """
    if not active:
        yield
        return
    with _SWITCH_LOCK:
        if _SWITCH["depth"] == 0:
            old = sys.getswitchinterval()
            _SWITCH["saved"] = old
            if old > GIL_SWITCH_INTERVAL_S:
                sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        _SWITCH["depth"] += 1
    try:
        yield
    finally:
        with _SWITCH_LOCK:
            _SWITCH["depth"] -= 1
            if _SWITCH["depth"] == 0:
                sys.setswitchinterval(_SWITCH["saved"])


def _modal_engine(
    F: FloatArray,
    G: FloatArray,
    H: FloatArray,
    J: FloatArray,
    L1: int,
    L2: int,
    dense: _LiftedEngine,
) -> _ModalEngine | None:
    """Build a modal engine when ``F`` has a well-conditioned eigenbasis, else None."""
    n = F.shape[0]
    if n == 0:
        return None
    try:
        lam, W = la.eig(F)
    except (la.LinAlgError, ValueError):
        return None
    W = W / np.linalg.norm(W, axis=0)
    cond = float(np.linalg.cond(W))
    if not np.isfinite(cond) or cond > MODAL_MAX_CONDITION:
        return None
    keep = np.flatnonzero(lam.imag >= 0)
    if 2 * np.count_nonzero(lam.imag > 0) + np.count_nonzero(lam.imag == 0) != n:
        return None
    Wi = np.linalg.inv(W)
    Wh = W[:, keep] * np.where(lam[keep].imag > 0, 2.0, 1.0)
    return _ModalEngine(F, G, H, J, lam[keep], Wh, Wi[keep], L1, L2, dense)


MODAL_L1, MODAL_L2 = 4, 16

#: Shortest batch that :meth:`KalmanObserver.run` splits over worker threads.
PARALLEL_MIN_SAMPLES = 16384

#: Largest eigenvector condition number of ``A - K C`` for the modal engine (rounding
#: error about ``cond * 1e-16``); above it the dense lifted engine is used.
MODAL_MAX_CONDITION = 1e4


def _signal_block(name: str, x: ArrayLike | None, rows: int, n_samples: int | None) -> FloatArray:
    if x is None:
        if rows == 0 and n_samples is not None:
            return np.zeros((0, n_samples))
        raise DimensionError(f"{name} is missing")
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DimensionError(f"{name} is not numeric: {exc}") from None
    if arr.ndim == 1 and rows == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[0] != rows:
        raise DimensionError(f"{name} has shape {arr.shape}, expected ({rows}, n_samples)")
    if n_samples is not None and arr.shape[1] != n_samples:
        raise DimensionError(f"{name} has {arr.shape[1]} samples, expected {n_samples}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise DimensionError(f"{name} has a non-finite sample at channel {bad[0]}, index {bad[1]}")
    return arr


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
        ``PARALLEL_MIN_SAMPLES`` samples): the chunks' zero-start boundary states and then
        their segments run on a shared pool. Such a long batch holds BLAS at one thread
        meanwhile, whatever the worker count (by threadpoolctl, when it runs more: set
        ``OPENBLAS_NUM_THREADS=1`` to spare that limit's library scan); with more than
        one worker the process's GIL switch interval is also shortened to
        ``GIL_SWITCH_INTERVAL_S`` meanwhile (and restored), or the workers run one after
        the other. Default ``min(2, os.cpu_count())``; 1 runs everything in the calling
        thread. The numbers do not depend on it beyond rounding.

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
        if workers is not None and (not isinstance(workers, int) or workers < 1):
            raise DimensionError(f"workers must be a positive integer, got {workers!r}")
        self.workers = min(2, os.cpu_count() or 1) if workers is None else workers
        if engine not in ("auto", "modal", "dense"):
            raise DimensionError(f"engine must be 'auto', 'modal' or 'dense', got {engine!r}")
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
        L1, L2 = (16, 8) if n <= 100 else (8, 4)
        dense = _LiftedEngine(F, G, H, J, L1, L2)
        self._engine: _LiftedEngine | _ModalEngine = dense
        if engine == "modal" or (engine == "auto" and n <= 100):
            modal = _modal_engine(F, G, H, J, MODAL_L1, MODAL_L2, dense)
            if modal is not None:
                self._engine = modal
            elif engine == "modal":
                raise NumericalError(
                    "A - K C has no well-conditioned eigenbasis: use engine='dense'"
                )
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
        if x0 is None:
            return np.zeros(n)
        return as_matrix("x0", np.reshape(np.asarray(x0, dtype=np.float64), (-1, 1)), (n, 1))[
            :, 0
        ].copy()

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

    def _out_buffer(
        self, out: np.ndarray | None, N: int, signals: Sequence[np.ndarray]
    ) -> FloatArray:
        """Check a caller's result buffer (see :meth:`run`), or allocate one."""
        q = self.model.n_states + self.model.n_outputs
        if out is None:
            return np.empty((N, q))
        if not isinstance(out, np.ndarray):
            raise DimensionError(f"out must be a numpy array, got {type(out).__name__}")
        if out.shape != (N, q):
            raise DimensionError(f"out has shape {out.shape}, expected {(N, q)} (samples, n + p)")
        if out.dtype != np.float64:
            raise DimensionError(f"out has dtype {out.dtype}, expected float64")
        if not out.flags.c_contiguous:
            raise DimensionError("out is not C-contiguous")
        if not out.flags.writeable:
            raise DimensionError("out is read-only")
        if any(np.may_share_memory(out, s) for s in signals):
            raise DimensionError("out shares memory with u or y")
        return cast("FloatArray", out)

    def _step(
        self, u: ArrayLike | None, y: ArrayLike, x0: FloatArray, out: np.ndarray | None = None
    ) -> ObserverOutput:
        model = self.model
        n, m, p = model.n_states, model.n_inputs, model.n_outputs
        Y = _signal_block("y", y, p, None)
        N = Y.shape[1]
        U = _signal_block("u", u, m, N)
        buf = self._out_buffer(out, N, (U, Y))
        E = np.empty((p, N))
        nis = np.empty(N)
        whiten = self._whiten

        def post(rows: FloatArray, first: int) -> None:
            """Innovations ``y - y^`` and their NIS for output rows ``first:``."""
            sl = slice(first, first + rows.shape[0])
            dst = nis[sl]
            if p == 0:
                dst[...] = 0.0
                return
            for j in range(p):  # column by column: contiguous y rows and E rows
                np.subtract(Y[j, sl], rows[:, n + j], out=E[j, sl])
            w = whiten @ E[:, sl]
            np.multiply(w[0], w[0], out=dst)
            for j in range(1, p):
                dst += w[j] * w[j]

        if isinstance(self._engine, _ModalEngine) and m + p > 0:
            chans = [np.ascontiguousarray(row) for row in (*U, *Y)]
            long = N >= PARALLEL_MIN_SAMPLES
            workers = self.workers if long else 1
            # a long batch holds BLAS at one thread also on one worker: two BLAS threads
            # spinning around its thousands of small GEMMs cost 3x the CPU here, far more
            # than taking the limit (short updates are left alone: the limit's library
            # scan would outweigh them)
            with one_blas_thread(long and _blas_needs_limit()), _short_gil_switch(workers > 1):
                res, x_next = self._engine.run(chans, x0, post, workers, buf)
        else:
            V = np.empty((N, m + p))
            V[:, :m] = U.T
            V[:, m:] = Y.T
            eng = self._engine
            dense = eng.dense if isinstance(eng, _ModalEngine) else eng  # also without signals
            res, x_next = dense.run(V, x0, buf)
            post(res, 0)
        return ObserverOutput(
            states=res[:, :n].T,
            outputs=res[:, n : n + p].T,
            innovations=E,
            nis=nis,
            final_state=x_next,
        )
