"""Process-wide thread settings shared by every caller, and the observer's worker pool.

Two settings of the whole process are changed for the length of a call: BLAS held at one
thread, and a short interpreter switch interval. n4sid works on narrow matrices where a
threaded BLAS only wakes and synchronises threads (on the 2-core machines: 1.6 s with one
OpenBLAS thread against 2.7-10 s with two), and the batch Kalman observer runs its own two
worker threads, each of which must call BLAS single-threaded and must win the interpreter
back quickly after each BLAS call. Overlapping callers from several threads therefore share
one depth-counted hold per setting (:class:`_SharedSetting`): the first to enter applies
it, the last to leave restores what was there before (nested threadpoolctl contexts exiting
out of order would leave BLAS at one thread for the whole process).

The worker pool and the dependency-ordered task runner of the batch observer live here
too: they are the only other threads the observer package starts.
"""

from __future__ import annotations

import contextlib
import sys
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

try:
    from threadpoolctl import ThreadpoolController
except ImportError:  # pragma: no cover - threadpoolctl absent
    ThreadpoolController = None

__all__ = [
    "GIL_SWITCH_INTERVAL_S",
    "blas_needs_limit",
    "one_blas_thread",
    "run_tasks",
    "short_switch_interval",
    "worker_pool",
]

#: Interpreter switch interval (s) while a multi-worker batch runs: the caller's numpy
#: calls on small slabs release and retake the GIL every microsecond or so, and a worker
#: coming back from a BLAS call (GIL released) lost every race for it until the default
#: 5 ms interval forced a switch: two workers ran one after the other (wall = CPU time,
#: 12.5 ms for 90k samples); at 0.1 ms they overlap (7.5 ms wall, 13.5 ms CPU). 0.5 ms
#: gave nothing, 0.02 ms nothing either (switching for its own sake).
GIL_SWITCH_INTERVAL_S = 1e-4


class _SharedSetting(contextlib.AbstractContextManager[None]):
    """One process-wide setting held by overlapping callers, depth-counted.

    Used as a context manager from any number of threads at once: ``apply()`` changes the
    setting and returns the function that undoes it; it runs when the first holder
    enters, the undo when the last one leaves. (A class rather than a generator: entering
    costs a third less, and the short streaming updates enter twice per call.)
    """

    def __init__(self, apply: Callable[[], Callable[[], None]]) -> None:
        self._apply = apply
        self._lock = threading.Lock()
        self._depth = 0
        self._undo: Callable[[], None] | None = None

    def __enter__(self) -> None:
        with self._lock:
            if self._depth == 0:
                self._undo = self._apply()
            self._depth += 1

    def __exit__(self, *exc: object) -> None:
        with self._lock:
            self._depth -= 1
            if self._depth == 0 and self._undo is not None:
                self._undo()
                self._undo = None


_SCAN_LOCK = threading.Lock()
_SCAN: dict[str, Any] = {"controller": None, "modules": -1}


def _controller() -> Any:
    """Return the loaded thread-pool libraries, rescanned only when ``sys.modules`` grew.

    A ``ThreadpoolController`` scans every loaded shared library (5-8 ms here, a third of
    a batch observer run); a new BLAS arrives only with the extension module that loads it
    (scipy's, slycot's), so a grown ``sys.modules`` is the cue to rescan. The thread
    counts read from the cached controller are live (one library call each).
    """
    with _SCAN_LOCK:
        n_mod = len(sys.modules)
        if _SCAN["controller"] is None or _SCAN["modules"] != n_mod:
            _SCAN["controller"] = ThreadpoolController()
            _SCAN["modules"] = n_mod
        return _SCAN["controller"]


def _limit_blas() -> Callable[[], None]:
    limiter = _controller().limit(limits=1, user_api="blas")
    return limiter.restore_original_limits  # type: ignore[no-any-return]


def _shorten_switch_interval() -> Callable[[], None]:
    old = sys.getswitchinterval()
    if old > GIL_SWITCH_INTERVAL_S:  # an interval already as short is left alone
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    return lambda: sys.setswitchinterval(old)


_BLAS = _SharedSetting(_limit_blas)
_SWITCH = _SharedSetting(_shorten_switch_interval)
_NOTHING = contextlib.nullcontext()


def one_blas_thread(active: bool = True) -> contextlib.AbstractContextManager[None]:
    """Hold BLAS at one thread for the block (shared, depth-counted; a no-op if inactive)."""
    return _BLAS if active and ThreadpoolController is not None else _NOTHING


def short_switch_interval(active: bool = True) -> contextlib.AbstractContextManager[None]:
    """Hold ``sys.getswitchinterval()`` at :data:`GIL_SWITCH_INTERVAL_S` for the block."""
    return _SWITCH if active else _NOTHING


def blas_needs_limit() -> bool:
    """Whether some loaded BLAS runs more than one thread (so the workers must limit it).

    With BLAS already at one thread (``OPENBLAS_NUM_THREADS=1``, or another caller holding
    the shared limit) the workers skip :func:`one_blas_thread` and its library scan. A
    limit another caller releases meanwhile only costs speed (BLAS threads compete with
    the workers), never numbers.
    """
    if ThreadpoolController is None:  # pragma: no cover - threadpoolctl absent
        return False
    libs = _controller().lib_controllers
    return any(lib.user_api == "blas" and lib.num_threads > 1 for lib in libs)


_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


def worker_pool(workers: int) -> ThreadPoolExecutor | None:
    """Return the shared worker pool (created on first use), or None for one worker."""
    global _POOL
    if workers <= 1:
        return None
    with _POOL_LOCK:
        if _POOL is None or _POOL._max_workers < workers:
            _POOL = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="modescope-kalman")
        return _POOL


def run_tasks(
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
