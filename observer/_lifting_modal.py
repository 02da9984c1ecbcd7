"""Block lifting with the block-boundary states in the eigenbasis of ``F``: the modal engine.

When ``F = A - K C`` has a well-conditioned eigenbasis the boundary states of the lifting
(:mod:`observer._lifting`) are carried in modal coordinates (one complex first-order
recursion per mode), which removes the ``n x n`` products of the second level: the
super-block drives are one GEMM from the inputs, their recursion one ``lfilter`` per mode,
and the per-block states ``L2 - 1`` elementwise first-order steps over a whole segment of
the batch at once (position-major, so every step is one numpy call over thousands of
values), whose outputs then come from a short level-1 lifting (``L1 = 4`` samples per GEMM
row: fewer zero products in the block-Toeplitz input part than longer blocks), in
cache-sized GEMM tiles. Chunks of the batch are independent given their start states
(linearity: a zero-start pass, then the start state's free response), so long batches run
on two worker threads: zero-start passes in parallel, one first-order step per chunk and
mode, then the segments in parallel, each thread taking the next.
"""

from __future__ import annotations

import functools
import itertools
import threading
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as la
import scipy.signal as sig

from ._threads import run_tasks, worker_pool
from .types import FloatArray

if TYPE_CHECKING:  # the dense engine it falls back on (which imports this module)
    from ._lifting import LiftedEngine

__all__ = [
    "MODAL_L1",
    "MODAL_L2",
    "MODAL_MAX_CONDITION",
    "SEGMENT_TILES",
    "TILE_SUPERBLOCKS",
    "ModalEngine",
    "modal_engine",
    "powers",
]

#: Block length and blocks per super-block of the modal engine.
MODAL_L1, MODAL_L2 = 4, 16

#: Largest eigenvector condition number of ``A - K C`` for the modal engine (rounding
#: error about ``cond * 1e-16``); above it the dense lifted engine is used.
MODAL_MAX_CONDITION = 1e4

#: Chunks per worker thread in :meth:`ModalEngine.run` (1 measured best of 1, 2, 4) and
#: the fewest super-blocks in a chunk (so small runs stay in one chunk).
CHUNKS_PER_WORKER, MIN_CHUNK_SUPERBLOCKS = 1, 64

#: Super-blocks per GEMM tile in :meth:`ModalEngine._gemm` (its outputs, 1 MB for the
#: paper's size, stay in cache for ``post``).
TILE_SUPERBLOCKS = 64

#: GEMM tiles per segment of :meth:`ModalEngine._emit`, the unit of work of a thread:
#: the block-boundary steps run over a whole segment at once (numpy calls over thousands
#: of values, which release the GIL, where per-tile calls held it: two threads on
#: per-tile steps ran slower than one), small enough for the rows to stay in cache.
SEGMENT_TILES = 4


def powers(F: FloatArray, k: int) -> list[FloatArray]:
    """Return ``[F^0, F^1, ..., F^k]``."""
    out = [np.eye(F.shape[0])]
    for _ in range(k):
        out.append(F @ out[-1])
    return out


class ModalEngine:
    """The same recursion with the block-boundary states in the eigenbasis of ``F``.

    Level 1 is the dense lifted GEMM of :class:`LiftedEngine`, but fed with the modal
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
        dense: LiftedEngine,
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
        Fp = powers(F, L1)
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
        chunks up to its own are through phase 1, taken one by one by :func:`run_tasks`,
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
        pool = worker_pool(workers) if len(spans) > 1 else None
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
        run_tasks(pool, workers, tasks, deps)
        c = start(n_chunks)
        x = np.real(self.Wh @ c)
        if nB * M < N:
            V = np.stack([ch[nB * M :] for ch in chans], axis=1)
            _, x = self.dense.run(V, x, out[nB * M :])
            if post is not None:
                post(out[nB * M :], nB * M)
        return out, x


def modal_engine(
    F: FloatArray, G: FloatArray, H: FloatArray, J: FloatArray, dense: LiftedEngine
) -> ModalEngine | None:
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
    return ModalEngine(F, G, H, J, lam[keep], Wh, Wi[keep], MODAL_L1, MODAL_L2, dense)
