"""One process-wide "BLAS on one thread" limit, shared by every caller.

n4sid works on narrow matrices where a threaded BLAS only wakes and synchronises threads
(on the 2-core machines: 1.6 s with one OpenBLAS thread against 2.7-10 s with two), and the
batch Kalman observer runs its own two worker threads, each of which must call BLAS
single-threaded. The limit is process-wide, so overlapping callers from several threads
share one depth-counted limit: the first to enter sets it, the last to leave restores the
original thread counts (nested threadpoolctl contexts exiting out of order would leave BLAS
at one thread for the whole process).
"""

from __future__ import annotations

import contextlib
import sys
import threading
from collections.abc import Iterator
from typing import Any

try:
    from threadpoolctl import ThreadpoolController
except ImportError:  # pragma: no cover - threadpoolctl absent
    ThreadpoolController = None

_LOCK = threading.Lock()
_STATE: dict[str, Any] = {"depth": 0, "limiter": None, "controller": None, "modules": -1}


def _controller() -> Any:
    """Return the loaded BLAS libraries, rescanned only when ``sys.modules`` has grown.

    A ``ThreadpoolController`` scans every loaded shared library (5-8 ms here, a third
    of a batch observer run); a new BLAS arrives only with the extension module that
    loads it (scipy's, slycot's), so a grown ``sys.modules`` is the cue to rescan.
    Called under ``_LOCK``.
    """
    n_mod = len(sys.modules)
    if _STATE["controller"] is None or _STATE["modules"] != n_mod:
        _STATE["controller"] = ThreadpoolController()
        _STATE["modules"] = n_mod
    return _STATE["controller"]


@contextlib.contextmanager
def one_blas_thread(active: bool = True) -> Iterator[None]:
    """Hold BLAS at one thread for the duration of the block (shared, depth-counted)."""
    if not active or ThreadpoolController is None:
        yield
        return
    with _LOCK:
        if _STATE["depth"] == 0:
            # rescanned when modules were imported since: a BLAS loaded after import
            # (scipy's, slycot's) is limited too
            _STATE["limiter"] = _controller().limit(limits=1, user_api="blas")
        _STATE["depth"] += 1
    try:
        yield
    finally:
        with _LOCK:
            _STATE["depth"] -= 1
            if _STATE["depth"] == 0:
                _STATE["limiter"].restore_original_limits()
                _STATE["limiter"] = None
