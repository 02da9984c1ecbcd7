"""Exact block lifting of the observer recursion: engine choice, dense engine, the run.

The observer recursion ``x[k+1] = F x[k] + G v[k]``, ``o[k] = H x[k] + J v[k]`` (``F = A -
K C``, ``v = [u; y]``, ``o = [x^; y^]``) is evaluated exactly by *block lifting*
(Khargonekar, Poolla & Tannenbaum 1985, IEEE TAC 30, p. 1088; the lifted state is a sample
every ``L1`` steps): ``L1`` outputs of a block are one row of a GEMM over the block's
boundary state and its ``L1`` inputs, the boundary states at a stride of ``L1`` come from a
second lifting over ``L2`` blocks, and only one ``n x n`` step per ``L1 * L2`` samples is
left to Python. Every term is a product of powers of ``F``, so the result equals the plain
recursion to rounding (tested to 1e-12 relative).

When ``F`` has a well-conditioned eigenbasis the boundary states are carried in modal
coordinates instead (:mod:`observer._lifting_modal`, which also splits long batches over
worker threads); the dense engine below then serves the short runs and the tails.
:func:`run` evaluates either and fills the innovations and their NIS as the output rows
come out (while they are in cache).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ._lifting_modal import ModalEngine, modal_engine, powers
from ._threads import blas_needs_limit, one_blas_thread, short_switch_interval
from .errors import NumericalError
from .types import FloatArray

__all__ = ["MODAL_MAX_STATES", "PARALLEL_MIN_SAMPLES", "LiftedEngine", "choose_engine", "run"]

#: Shortest batch that :func:`run` splits over worker threads.
PARALLEL_MIN_SAMPLES = 16384

#: States up to which ``engine="auto"`` takes the modal engine and the dense engine lifts
#: 16 x 8 samples (above it 8 x 4: the level-2 weights grow as ``n^2 L1^2 L2^2``).
MODAL_MAX_STATES = 100


class LiftedEngine:
    """Exact evaluation of ``x[k+1] = F x + G v``, ``o[k] = H x + J v`` by two-level lifting."""

    def __init__(
        self, F: FloatArray, G: FloatArray, H: FloatArray, J: FloatArray, L1: int, L2: int
    ) -> None:
        n, mt = G.shape
        q = H.shape[0]
        M = L1 * L2
        self.n, self.mt, self.q, self.L1, self.L2 = n, mt, q, L1, L2
        Fp = powers(F, M)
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


def choose_engine(
    F: FloatArray, G: FloatArray, H: FloatArray, J: FloatArray, engine: str
) -> LiftedEngine | ModalEngine:
    """Build the engine asked for: ``"auto"``, ``"modal"`` or ``"dense"`` (checked before).

    Raises
    ------
    NumericalError
        For ``"modal"`` when ``F`` has no well-conditioned eigenbasis.
    """
    n = F.shape[0]
    L1, L2 = (16, 8) if n <= MODAL_MAX_STATES else (8, 4)
    dense = LiftedEngine(F, G, H, J, L1, L2)
    if engine == "dense" or (engine == "auto" and n > MODAL_MAX_STATES):
        return dense
    modal = modal_engine(F, G, H, J, dense)
    if modal is not None:
        return modal
    if engine == "modal":
        raise NumericalError("A - K C has no well-conditioned eigenbasis: use engine='dense'")
    return dense


def run(
    engine: LiftedEngine | ModalEngine,
    U: FloatArray,
    Y: FloatArray,
    x0: FloatArray,
    whiten: FloatArray,
    workers: int,
    buf: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Run the observer over checked ``U`` (m, N), ``Y`` (p, N) from ``x0`` (n,).

    Returns the ``(N, n + p)`` rows ``[x^, y^]`` (written into ``buf``), the next state
    ``(n,)``, the innovations ``(p, N)`` and their NIS ``(N,)`` (``whiten`` is ``Lw`` with
    ``Lw^T Lw = S^-1``). A batch of at least :data:`PARALLEL_MIN_SAMPLES` on the modal
    engine runs on ``workers`` threads with BLAS at one thread, the switch interval
    shortened when ``workers > 1``.
    """
    m, (p, N) = U.shape[0], Y.shape
    n = x0.shape[0]
    E = np.empty((p, N))
    nis = np.empty(N)
    post = _innovations(Y, n, whiten, E, nis)
    if isinstance(engine, ModalEngine) and m + p > 0:
        chans = [np.ascontiguousarray(row) for row in (*U, *Y)]
        long = N >= PARALLEL_MIN_SAMPLES
        workers = workers if long else 1
        # a long batch holds BLAS at one thread also on one worker: two BLAS threads
        # spinning around its thousands of small GEMMs cost 3x the CPU here, far more
        # than taking the limit (short updates are left alone: the limit's library
        # scan would outweigh them)
        with one_blas_thread(long and blas_needs_limit()), short_switch_interval(workers > 1):
            res, x_next = engine.run(chans, x0, post, workers, buf)
    else:
        V = np.empty((N, m + p))
        V[:, :m] = U.T
        V[:, m:] = Y.T
        dense = engine.dense if isinstance(engine, ModalEngine) else engine  # also no signals
        res, x_next = dense.run(V, x0, buf)
        post(res, 0)
    return res, x_next, E, nis


def _innovations(
    Y: FloatArray, n: int, whiten: FloatArray, E: FloatArray, nis: FloatArray
) -> Callable[[FloatArray, int], None]:
    """Return ``post(rows, first)``: innovations ``y - y^`` and their NIS for rows ``first:``.

    ``rows`` are finished ``[x^, y^]`` output rows; ``E`` and ``nis`` are filled in place
    (from the worker threads, each on its own rows).
    """
    p = Y.shape[0]

    def post(rows: FloatArray, first: int) -> None:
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

    return post
