"""Where a session's :class:`~server.services.pipeline.Pipeline` runs: a worker process.

Each session owns one single-process ``ProcessPoolExecutor`` (spawn start method), so the
observers never run on the event loop and a crash (even a segfault) of one session's
worker breaks nothing else. :class:`WorkerHandle` restarts a dead worker, rebuilds the
pipeline from its config and seeks to where it was; the session counts the restarts and
tells its clients. With ``mode="thread"`` (tests) the same functions run in a thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing
import os
import sys
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, Literal

from .events import Event
from .pipeline import Pipeline, PipelineConfig

__all__ = ["WorkerDiedError", "WorkerHandle", "run_in_subprocess", "single_threaded_children"]

# Pipelines living in this (worker) process, by session id.
_PIPELINES: dict[str, Pipeline] = {}


def _w_open(cfg: PipelineConfig, position_s: float) -> dict[str, Any]:
    pipe = Pipeline(cfg)
    if position_s:
        pipe.seek(position_s)
    _PIPELINES[cfg.session_id] = pipe
    return pipe.info()


def _w_advance(sid: str, target_s: float, fast: bool) -> tuple[float, list[Event]]:
    pipe = _PIPELINES[sid]
    events = pipe.advance(target_s, fast=fast)
    return pipe.position_s, events


def _w_seek(sid: str, position_s: float) -> float:
    pipe = _PIPELINES[sid]
    pipe.seek(position_s)
    return pipe.position_s


def _w_feed(sid: str, signals: dict[str, list[float]]) -> tuple[float, list[Event]]:
    pipe = _PIPELINES[sid]
    pipe.feed(signals)
    events = pipe.advance(0.0)
    return pipe.position_s, events


def _w_close(sid: str) -> None:
    _PIPELINES.pop(sid, None)


def _w_crash() -> None:  # pragma: no cover - runs in the worker, kills it
    os._exit(3)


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


class WorkerDiedError(RuntimeError):
    """The worker process died; the handle has restarted it."""


class WorkerHandle:
    """One session's worker: open, advance, seek, feed; restart on death."""

    def __init__(self, cfg: PipelineConfig, *, mode: Literal["process", "thread"]) -> None:
        self.cfg = cfg
        self.mode = mode
        self.position_s = 0.0
        self.restarts = 0
        self._ex: Executor | None = None
        self.info: dict[str, Any] = {}

    def _executor(self) -> Executor:
        if self._ex is None:
            if self.mode == "process":
                self._ex = ProcessPoolExecutor(
                    max_workers=1, mp_context=multiprocessing.get_context("spawn")
                )
            else:
                self._ex = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pipeline")
        return self._ex

    async def _call(self, fn: Any, *args: Any) -> Any:
        loop = asyncio.get_running_loop()
        try:
            with single_threaded_children():
                fut = self._executor().submit(fn, *args)
            return await asyncio.wrap_future(fut, loop=loop)
        except BrokenProcessPool:
            await self._restart()
            raise WorkerDiedError("the session's worker process died and was restarted") from None

    async def open(self) -> dict[str, Any]:
        """Build the pipeline in the worker; return its static info."""
        self.info = await self._call(_w_open, self.cfg, self.position_s)
        return self.info

    async def _restart(self) -> None:
        self.restarts += 1
        old, self._ex = self._ex, None
        if old is not None:
            old.shutdown(wait=False, cancel_futures=True)
        loop = asyncio.get_running_loop()
        with single_threaded_children():
            fut = self._executor().submit(_w_open, self.cfg, self.position_s)
        self.info = await asyncio.wrap_future(fut, loop=loop)

    async def advance(self, target_s: float, *, fast: bool = False) -> list[Event]:
        """Process up to ``target_s``; return the events."""
        pos, events = await self._call(_w_advance, self.cfg.session_id, target_s, fast)
        self.position_s = float(pos)
        return list(events)

    async def seek(self, position_s: float) -> float:
        """Jump to ``position_s``."""
        self.position_s = float(await self._call(_w_seek, self.cfg.session_id, position_s))
        return self.position_s

    async def feed(self, signals: dict[str, list[float]]) -> list[Event]:
        """Append live samples and process them."""
        pos, events = await self._call(_w_feed, self.cfg.session_id, signals)
        self.position_s = float(pos)
        return list(events)

    async def crash(self) -> None:
        """Kill the worker process (tests of the restart path)."""
        if self.mode == "process":
            await self._call(_w_crash)
        else:
            _PIPELINES.pop(self.cfg.session_id, None)
            self.restarts += 1
            self.info = await self._call(_w_open, self.cfg, self.position_s)
            raise WorkerDiedError("the session's worker was restarted")

    async def close(self) -> None:
        """Stop the worker; a worker process is terminated, even in the middle of a block.

        ``shutdown(wait=False)`` alone lets a busy worker run its call to the end, which at
        100x or speed 0 can be minutes of CPU after its server has exited.
        """
        ex, self._ex = self._ex, None
        if ex is None:
            return
        if self.mode == "thread":
            _PIPELINES.pop(self.cfg.session_id, None)
        procs = list((getattr(ex, "_processes", None) or {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            with contextlib.suppress(Exception):
                proc.terminate()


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
