"""Identification jobs: the identification service on stored recordings, in a worker process.

Each job runs :func:`server.services.identification.identify_recordings` in its own
spawned process and reports progress through a queue; the result is stored as a model.
Cancelling terminates the process; a crash of the process (even a segfault) only fails
its job.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing
import queue as queue_mod
import uuid
from dataclasses import dataclass, field
from typing import Any

from ..settings import Settings
from .errors import ConflictError, InvalidInputError, NotFoundError
from .identification import Identified, default_signals, identify_recordings, user_error
from .models import ModelStore
from .recordings import RecordingStore
from .worker import single_threaded_children

__all__ = ["IdentificationManager", "Job"]


def _job_main(args: dict[str, Any], q: Any) -> None:  # pragma: no cover - child process
    def progress(f: float) -> None:
        with contextlib.suppress(Exception):
            q.put(("progress", float(f)))

    try:
        q.put(("done", identify_recordings(**args, progress=progress)))
    except Exception as exc:
        q.put(("failed", user_error(exc)))


@dataclass
class Job:
    """One identification job."""

    id: str
    request: dict[str, Any]
    state: str = "queued"
    progress: float = 0.0
    model: str | None = None
    error: str | None = None
    proc: Any = None
    task: asyncio.Task[None] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def view(self) -> dict[str, Any]:
        """Return the body of ``GET /api/identifications/{id}``."""
        return {
            "id": self.id,
            "state": self.state,
            "progress": self.progress,
            "model": self.model,
            "error": self.error,
            **self.extra,
        }


class IdentificationManager:
    """Runs jobs one at a time (two cores are shared with the sessions)."""

    def __init__(
        self, *, settings: Settings, recordings: RecordingStore, models: ModelStore
    ) -> None:
        self.settings = settings
        self.recordings = recordings
        self.models = models
        self.jobs: dict[str, Job] = {}
        self._sem = asyncio.Semaphore(1)

    def submit(
        self,
        recordings: list[str],
        inputs: list[str] | None,
        outputs: list[str] | None,
        order: int | None,
        name: str | None = None,
    ) -> Job:
        """Validate the request and queue a job."""
        if order is not None and order > self.settings.max_model_order:
            raise InvalidInputError(
                f"order {order} is above this server's limit of {self.settings.max_model_order}"
            )
        summaries = [self.recordings.get(r) for r in recordings]
        # the first recording's order (xCorr, zCorr, tyCorr), not sorted: the model's input
        # and output order is the one given to identification
        common = list(summaries[0]["signals"])
        for s in summaries[1:]:
            common = [c for c in common if c in set(s["signals"])]
        d_in, d_out = default_signals(common)
        ins = list(inputs) if inputs else d_in
        outs = list(outputs) if outputs else d_out
        missing = [s for s in (*ins, *outs) if s not in common]
        if missing:
            raise InvalidInputError(f"not every recording has the signals {', '.join(missing)}")
        if not ins or not outs:
            raise InvalidInputError("say which signals are inputs and which are outputs")
        paths = [str(self.recordings.path(r)) for r in recordings]
        job = Job(
            id=uuid.uuid4().hex[:12],
            request={"paths": paths, "inputs": ins, "outputs": outs, "order": order, "name": name},
        )
        self.jobs[job.id] = job
        job.task = asyncio.create_task(self._run(job))
        return job

    def get(self, job_id: str) -> Job:
        """Return a job; NotFoundError when unknown."""
        job = self.jobs.get(job_id)
        if job is None:
            raise NotFoundError(f"no identification with id {job_id!r}")
        return job

    async def cancel(self, job_id: str) -> Job:
        """Stop a queued or running job."""
        job = self.get(job_id)
        if job.state in ("done", "failed", "cancelled"):
            raise ConflictError(f"identification {job_id} is already {job.state}")
        job.state = "cancelled"
        job.error = "cancelled"
        if job.proc is not None:
            with contextlib.suppress(Exception):
                job.proc.terminate()
        if job.task is not None:
            job.task.cancel()
        return job

    async def wait(self, job_id: str) -> Job:
        """Wait for a job to end (tests, the demo)."""
        job = self.get(job_id)
        if job.task is not None:
            with contextlib.suppress(asyncio.CancelledError):
                await job.task
        return job

    async def _run(self, job: Job) -> None:
        async with self._sem:
            if job.state == "cancelled":
                return
            ctx = multiprocessing.get_context("spawn")
            q = ctx.Queue()
            proc = ctx.Process(target=_job_main, args=(job.request, q), daemon=True)
            job.proc = proc
            job.state = "running"
            with single_threaded_children():
                proc.start()
            loop = asyncio.get_running_loop()
            result: Any = None
            try:
                while True:
                    try:
                        msg = await loop.run_in_executor(None, q.get, True, 0.2)
                    except queue_mod.Empty:
                        if not proc.is_alive():
                            # drain what the child managed to say before it ended
                            try:
                                msg = q.get_nowait()
                            except queue_mod.Empty:
                                job.state = "failed"
                                job.error = (
                                    f"the identification process died (exit code {proc.exitcode})"
                                )
                                return
                        else:
                            continue
                    if msg[0] == "progress":
                        job.progress = min(1.0, max(job.progress, float(msg[1])))
                    elif msg[0] == "failed":
                        job.state, job.error = "failed", str(msg[1])
                        return
                    elif msg[0] == "done":
                        result = msg[1]
                        break
            finally:
                with contextlib.suppress(Exception):
                    proc.join(timeout=1.0)
                    if proc.is_alive():
                        proc.terminate()
                q.close()
            self._store(job, result)

    def _store(self, job: Job, result: Identified) -> None:
        from .models import parse_document

        doc = result.document
        try:
            model = parse_document(doc)
            entry = self.models.add(
                model, suspension=result.suspension, extra={**doc, **result.extra()}
            )
        except Exception as exc:
            job.state, job.error = "failed", f"the identified model was refused: {exc}"
            return
        job.model = entry.id
        job.progress = 1.0
        job.state = "done"
        job.extra = {"order_reason": result.order_reason, "notes": result.notes}

    async def close(self) -> None:
        """Stop every running job."""
        for job in self.jobs.values():
            if job.state in ("queued", "running"):
                with contextlib.suppress(Exception):
                    await self.cancel(job.id)
