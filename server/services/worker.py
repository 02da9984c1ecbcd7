"""Where the sessions' :class:`~server.services.pipeline.Pipeline` objects run: workers.

A :class:`WorkerPool` holds up to ``size`` single-process ``ProcessPoolExecutor``
workers (spawn start method), so the observers never run on the event loop; a session
gets a worker of its own while the pool has room and shares the least loaded one after
(see :class:`WorkerPool` for why). :class:`WorkerHandle` is one session's pipeline in
its worker: a worker that dies (even a segfault) breaks no other worker; it is started
again and each session it held rebuilds its pipeline from its config at the position it
was at, counts the restart and tells its clients. With ``mode="thread"`` (tests) the
same functions run in threads.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing
import os
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Literal

from observer import FloatArray

from .events import Event
from .pipeline import Pipeline, PipelineConfig
from .subprocess_run import run_in_subprocess, single_threaded_children

__all__ = [
    "WorkerDiedError",
    "WorkerHandle",
    "WorkerPool",
    "run_in_subprocess",
    "single_threaded_children",
]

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


def _w_feed(sid: str, data: FloatArray) -> tuple[float, list[Event]]:
    pipe = _PIPELINES[sid]
    events = pipe.feed(data)
    return pipe.position_s, events


def _w_close(sid: str) -> None:
    _PIPELINES.pop(sid, None)


def _w_crash() -> None:  # pragma: no cover - runs in the worker, kills it
    os._exit(3)


class WorkerDiedError(RuntimeError):
    """The worker process died; the handle has restarted it."""


def _w_ready() -> int:
    """Answer once the worker is up (its imports done): the session's start-up phase."""
    return os.getpid()


class _Slot:
    """One worker (process or thread) and the sessions whose pipelines live in it.

    ``generation`` counts the worker's lives: a handle whose pipeline was opened in an
    earlier life opens it again before its next call (another session's crash took it).
    """

    def __init__(self, mode: Literal["process", "thread"]) -> None:
        self.mode = mode
        self.sessions: set[str] = set()
        self.generation = 0
        self._ex: Executor | None = None
        self._up: Future[int] | None = None
        #: calls submitted and not done: the worker's, not the callers' (a caller cancelled
        #: by a session's stop leaves its call running in the worker)
        self._pending: set[Future[Any]] = set()

    def executor(self) -> Executor:
        if self._ex is None:
            with single_threaded_children():
                if self.mode == "process":
                    self._ex = ProcessPoolExecutor(
                        max_workers=1, mp_context=multiprocessing.get_context("spawn")
                    )
                else:
                    self._ex = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pipeline")
                self._up = self._ex.submit(_w_ready)
        return self._ex

    def submit(self, fn: Any, *args: Any) -> Future[Any]:
        """Submit a call to the worker (started if need be)."""
        fut = self.executor().submit(fn, *args)
        self._pending.add(fut)
        fut.add_done_callback(self._pending.discard)
        return fut

    @property
    def busy(self) -> bool:
        """Whether a call is running or waiting in the worker."""
        return any(not f.done() for f in tuple(self._pending))

    @property
    def running(self) -> bool:
        """Whether the worker has been started (and not stopped since)."""
        return self._ex is not None

    async def started(self) -> None:
        """Wait until the worker has started (a spawned process has imported its modules)."""
        self.executor()
        assert self._up is not None
        with contextlib.suppress(BrokenProcessPool):  # the next call restarts it
            await asyncio.wrap_future(self._up)

    def replace(self, generation: int) -> None:
        """Replace the worker of life ``generation``, which died (the next call starts one)."""
        if generation != self.generation:
            return  # another session's call has replaced it already
        self.generation += 1
        self.terminate()

    def terminate(self) -> None:
        """Stop the worker now; a worker process is terminated even in the middle of a call.

        ``shutdown(wait=False)`` alone lets a busy worker run its call to the end, which at
        100x or speed 0 can be minutes of CPU after its server has exited.
        """
        ex, self._ex, self._up = self._ex, None, None
        if ex is None:
            return
        procs = list((getattr(ex, "_processes", None) or {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            with contextlib.suppress(Exception):
                proc.terminate()


class WorkerPool:
    """The workers the sessions' pipelines run in: up to ``size``, shared beyond that.

    A new session gets a worker of its own while there are fewer than ``size``, then
    shares the one with the fewest sessions. A process per session did not scale: 20 live
    suspensions started 20 spawned processes one after another (~1.5 s of imports each on
    a loaded 2-core machine, 30 s of backlog) and held 20 interpreters for 2 cores. The
    price of sharing: a worker that dies takes the pipelines of the sessions it holds,
    and each of them is rebuilt at its position (and tells its clients) as one alone was.
    ``prestart`` starts the workers before the first session needs one.
    """

    def __init__(self, *, mode: Literal["process", "thread"], size: int) -> None:
        if size < 1:
            raise ValueError(f"a worker pool needs at least one worker, got {size}")
        self.mode = mode
        self.size = int(size)
        self._slots: list[_Slot] = []

    def assign(self, session_id: str) -> _Slot:
        """Return the worker ``session_id`` runs in (a new one while the pool has room)."""
        idle = [s for s in self._slots if not s.sessions]
        if idle:
            slot = idle[0]
        elif len(self._slots) < self.size:
            slot = _Slot(self.mode)
            self._slots.append(slot)
        else:
            slot = min(self._slots, key=lambda s: len(s.sessions))
        slot.sessions.add(session_id)
        return slot

    def prestart(self) -> None:
        """Start every worker now (their imports run while nothing waits for them)."""
        while len(self._slots) < self.size:
            self._slots.append(_Slot(self.mode))
        for s in self._slots:
            s.executor()

    def release(self, session_id: str, slot: _Slot) -> bool:
        """Forget ``session_id``; stop a worker left busy with no session (then True).

        An idle worker stays up for the next session (its imports took seconds); a busy
        one would run its call to the end for nobody (minutes of CPU at speed 0).
        """
        slot.sessions.discard(session_id)
        if not slot.sessions and slot.busy:
            slot.terminate()
            return True
        return False

    def close(self) -> None:
        """Stop every worker."""
        for s in self._slots:
            s.sessions.clear()
            s.terminate()
        self._slots.clear()


class WorkerHandle:
    """One session's pipeline in a worker of the pool: open, advance, seek, feed; restart."""

    def __init__(self, cfg: PipelineConfig, *, pool: WorkerPool) -> None:
        self.cfg = cfg
        self.pool = pool
        self.position_s = 0.0
        self.restarts = 0
        self.info: dict[str, Any] = {}
        self._slot = pool.assign(cfg.session_id)
        self._generation: int | None = None  # the worker life the pipeline was opened in

    @property
    def shared_with(self) -> int:
        """How many other sessions run in this session's worker."""
        return len(self._slot.sessions) - 1

    async def started(self) -> None:
        """Wait for the worker to be up (the first phase of a session's start)."""
        await self._slot.started()

    async def _submit(self, fn: Any, *args: Any) -> Any:
        loop = asyncio.get_running_loop()
        return await asyncio.wrap_future(self._slot.submit(fn, *args), loop=loop)

    async def _call(self, fn: Any, *args: Any) -> Any:
        gen = self._slot.generation
        try:
            if self._generation != gen:  # another session's call found the worker dead
                await self._reopen()
                raise WorkerDiedError("the session's worker process died and was restarted")
            return await self._submit(fn, *args)
        except BrokenProcessPool:
            self._slot.replace(gen)
            await self._reopen()
            raise WorkerDiedError("the session's worker process died and was restarted") from None

    async def _reopen(self) -> None:
        self.restarts += 1
        gen = self._slot.generation
        self.info = await self._submit(_w_open, self.cfg, self.position_s)
        self._generation = gen

    async def open(self) -> dict[str, Any]:
        """Build the pipeline in the worker; return its static info."""
        gen = self._slot.generation
        self.info = await self._submit(_w_open, self.cfg, self.position_s)
        self._generation = gen
        return self.info

    async def advance(self, target_s: float, *, fast: bool = False) -> list[Event]:
        """Process up to ``target_s``; return the events."""
        pos, events = await self._call(_w_advance, self.cfg.session_id, target_s, fast)
        self.position_s = float(pos)
        return list(events)

    async def seek(self, position_s: float) -> float:
        """Jump to ``position_s``."""
        self.position_s = float(await self._call(_w_seek, self.cfg.session_id, position_s))
        return self.position_s

    async def feed(self, data: FloatArray) -> list[Event]:
        """Process whole blocks of live samples ``(n_signals, n_samples)``."""
        pos, events = await self._call(_w_feed, self.cfg.session_id, data)
        self.position_s = float(pos)
        return list(events)

    async def crash(self) -> None:
        """Kill the worker (tests of the restart path): its sessions are rebuilt."""
        if self.mode == "process":
            await self._call(_w_crash)
        else:
            _PIPELINES.pop(self.cfg.session_id, None)
            self.restarts += 1
            self.info = await self._submit(_w_open, self.cfg, self.position_s)
            raise WorkerDiedError("the session's worker was restarted")

    @property
    def mode(self) -> Literal["process", "thread"]:
        """Whether the pipeline runs in a worker process or (tests) a thread."""
        return self.pool.mode

    async def close(self) -> None:
        """Forget the pipeline (see :meth:`WorkerPool.release` for its worker)."""
        slot, sid = self._slot, self.cfg.session_id
        if self.mode == "thread":
            _PIPELINES.pop(sid, None)
        if self.pool.release(sid, slot) or self.mode == "thread":
            return
        if self._generation == slot.generation and slot.running:
            with contextlib.suppress(Exception):
                slot.submit(_w_close, sid)
