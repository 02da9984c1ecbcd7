"""Children of the server: one-shot calls in a fresh spawned process, with one BLAS thread.

:func:`run_in_subprocess` runs identification jobs and the demo's build;
:func:`single_threaded_children` is the environment every spawned child (these, and the
session workers of :mod:`.worker`) starts in.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["run_in_subprocess", "single_threaded_children"]

_BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def single_threaded_children() -> Iterator[None]:
    """Spawn workers with one BLAS thread each.

    A session's matrices are small (tens of states); multi-threaded BLAS on a shared
    two-core machine made a 51 x 51 SVD 100 times slower (30 ms instead of 0.3 ms), and
    several sessions run side by side anyway. Only children started inside see this.
    """
    old = {k: os.environ.get(k) for k in _BLAS_THREADS}
    os.environ.update(dict.fromkeys(_BLAS_THREADS, "1"))
    # A spawned child gets the parent's sys.path. Under pytest that holds tests/, whose
    # tests/observer (a plain directory) would shadow the observer package in the child
    # as a namespace package; leave such entries out while children start.
    old_path = list(sys.path)
    sys.path[:] = [p for p in old_path if not _shadows_a_package(p)]
    try:
        yield
    finally:
        sys.path[:] = old_path
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _shadows_a_package(entry: str) -> bool:
    base = Path(entry or ".")
    return any(
        (base / name).is_dir() and not (base / name / "__init__.py").exists()
        for name in ("observer", "recordings", "server")
    )


def _child(fn: Any, args: tuple[Any, ...], q: Any) -> None:  # pragma: no cover - child
    try:
        q.put(("done", fn(*args)))
    except BaseException as exc:
        q.put(("failed", f"{type(exc).__name__}: {exc}"))


async def run_in_subprocess(fn: Any, *args: Any) -> Any:
    """Run ``fn(*args)`` in a fresh spawned process; terminate it if cancelled.

    Raises
    ------
    RuntimeError
        When ``fn`` raised (its message is kept) or the process died.
    """
    import queue as queue_mod

    ctx = multiprocessing.get_context("spawn")
    q = ctx.Queue()
    proc = ctx.Process(target=_child, args=(fn, args, q), daemon=True)
    with single_threaded_children():
        proc.start()
    loop = asyncio.get_running_loop()
    try:
        while True:
            try:
                kind, value = await loop.run_in_executor(None, q.get, True, 0.2)
                break
            except queue_mod.Empty:
                if not proc.is_alive():
                    try:
                        kind, value = q.get_nowait()
                        break
                    except queue_mod.Empty:
                        raise RuntimeError(
                            f"the worker process died (exit code {proc.exitcode})"
                        ) from None
        if kind == "failed":
            raise RuntimeError(str(value))
        return value
    finally:
        if proc.is_alive():
            proc.join(timeout=1.0)
        if proc.is_alive():
            proc.terminate()
            proc.join(timeout=5.0)
        q.close()
