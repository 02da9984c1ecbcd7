"""The one identification service: ``observer.n4sid`` on recordings, for CLI and server.

:func:`identify_sources` is the whole path from recordings to a model document; the
``modescope identify`` command (:mod:`server.cli`) and the server's identification jobs
(:class:`IdentificationManager`, each job in its own spawned process that reports
progress through a queue) both call it, so the same recordings give the same model and
the same inputs the same refusal. Cancelling a job terminates its process; a crash of the
process (even a segfault) only fails its job.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing
import queue as queue_mod
import uuid
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

import observer
import recordings

from .errors import ConflictError, InvalidInputError, NotFoundError, ServiceError
from .sources import SignalSource, open_source
from .worker import single_threaded_children

__all__ = [
    "USER_ERRORS",
    "IdentificationManager",
    "Identified",
    "Job",
    "default_signals",
    "identify_recordings",
    "identify_sources",
    "user_error",
]

FloatArray = NDArray[np.float64]
Weighting = Literal["N4SID", "MOESP", "CVA"]
#: The errors that are the input's fault: their message is the whole answer.
USER_ERRORS: tuple[type[Exception], ...] = (
    ServiceError,
    observer.ObserverError,
    recordings.RecordingError,
)


def user_error(exc: BaseException) -> str:
    """Return the one sentence both the CLI and a failed job give for ``exc``."""
    if isinstance(exc, USER_ERRORS):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


def default_signals(signals: list[str]) -> tuple[list[str], list[str]]:
    """Return the coil (``*Corr``) and LVDT (``*Lvdt``) signals of a recording."""
    ins = [s for s in signals if s.split("/")[-1].endswith("Corr")]
    outs = [s for s in signals if s.split("/")[-1].endswith("Lvdt")]
    return ins, outs


@dataclass(frozen=True)
class Identified:
    """An identified model: its document (CONTRACT section 2) and how it was chosen."""

    document: dict[str, Any]
    suspension: str
    order: int
    order_reason: str
    singular_values: list[float]
    identified_from: list[str]
    notes: list[str]
    modes: list[dict[str, float]]

    def extra(self) -> dict[str, Any]:
        """Return the fields the model store keeps beside the document."""
        return {
            "singular_values": self.singular_values,
            "order_reason": self.order_reason,
            "identified_from": self.identified_from,
            "notes": self.notes,
        }


def _segment(
    label: str, src: SignalSource, inputs: list[str], outputs: list[str]
) -> tuple[float, FloatArray, FloatArray]:
    """Read one recording's inputs and outputs; refuse missing or non-finite samples."""
    names = [*inputs, *outputs]
    missing = [s for s in names if s not in src.signals]
    if missing:
        raise InvalidInputError(
            f"{label}: no signal {', '.join(missing)} (signals: {', '.join(src.signals)})"
        )
    # one pass over the file for inputs and outputs together (each read decodes every
    # chunk: two reads took twice the time of the first start's identification); the
    # reader's timing warning becomes the refusal below
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", recordings.TimingWarning)
        t, uy = src.read(names, 0.0, src.duration_s + 1.0)
    # splicing around a gap (what dropping the samples did) joins two stretches of data as
    # if they were one: the subspace step then fits a jump that never happened
    fix = (
        "identification needs every signal at every sample; cut the recording to a "
        "stretch without gaps"
    )
    bad = ~np.isfinite(uy)
    if bad.any():
        rows = [names[i] for i in np.flatnonzero(bad.any(axis=1))]
        first = int(np.flatnonzero(bad.any(axis=0))[0])
        raise InvalidInputError(
            f"{label}: {int(bad.sum())} samples of {', '.join(rows)} are missing or not "
            f"finite (NaN or infinity; the first at {float(t[first]):.3f} s): {fix}"
        )
    step = np.diff(t) * src.sample_rate_hz
    jumps = np.flatnonzero((step > 1.5) | (step < 0.5))
    if jumps.size:
        k = int(jumps[0])
        raise InvalidInputError(
            f"{label}: {jumps.size} gap(s) or irregular timestamp(s), the first a step of "
            f"{float(t[k + 1] - t[k]):.3f} s after {float(t[k]):.3f} s: {fix}"
        )
    return float(src.sample_rate_hz), uy[: len(inputs)], uy[len(inputs) :]


def identify_sources(
    sources: Sequence[tuple[str, SignalSource]],
    inputs: Sequence[str],
    outputs: Sequence[str],
    *,
    order: int | None = None,
    horizon: int | None = None,
    weighting: Weighting = "N4SID",
    name: str | None = None,
    progress: Callable[[float], None] | None = None,
) -> Identified:
    """Identify one model from several recordings (one segment each) with ``observer.n4sid``.

    An input that is exactly zero in every recording (the other coils of a single-coil
    excitation) cannot be identified (its columns of B and D are not seen in the data):
    it is left out and ``notes`` says so.

    Parameters
    ----------
    sources : sequence of (label, SignalSource)
        The recordings; ``label`` (a file name) names one in messages, its stem in
        ``identified_from``.
    inputs, outputs : sequence of str
        Signal names, present in every recording.
    order, horizon, weighting
        As :func:`observer.n4sid` (``order`` None: chosen from the singular values).
    name : str, optional
        Document name; default ``"<suspension> <inputs> -> <outputs>"``.
    progress : callable, optional
        Called with the fraction done, 0..1.

    Returns
    -------
    Identified

    Raises
    ------
    InvalidInputError
        No recording, no input or output named, a missing signal, sample rates that
        differ, missing or non-finite samples, or every input zero in every recording.
    observer.ObserverError
        When the subspace identification fails.
    """
    ins, outs = list(inputs), list(outputs)
    if not sources:
        raise InvalidInputError("give at least one recording")
    if not ins or not outs:
        raise InvalidInputError("say which signals are inputs and which are outputs")
    us: list[FloatArray] = []
    ys: list[FloatArray] = []
    fs = 0.0
    for label, src in sources:
        rate, u, y = _segment(label, src, ins, outs)
        fs = fs or rate
        if abs(rate - fs) > 1e-9 * fs:
            raise InvalidInputError(
                f"{label}: sampled at {rate:g} Hz, the first recording at {fs:g} Hz"
            )
        us.append(u)
        ys.append(y)
    silent = [s for i, s in enumerate(ins) if all(not np.any(u[i]) for u in us)]
    if len(silent) == len(ins):
        raise InvalidInputError(
            f"every input ({', '.join(ins)}) is zero in every recording: nothing excites "
            "the model; identify from recordings of an excitation"
        )
    notes: list[str] = []
    if silent:
        keep = [i for i, s in enumerate(ins) if s not in silent]
        us = [u[keep] for u in us]
        ins = [ins[i] for i in keep]
        notes.append(
            f"left out the input{'s' if len(silent) > 1 else ''} {', '.join(silent)}: "
            "all zero in every recording, so not identifiable"
        )
    res = observer.n4sid(
        us,
        ys,
        dt_s=1.0 / fs,
        order=order,
        horizon=horizon,
        weighting=weighting,
        input_names=ins,
        output_names=outs,
        progress=progress,
    )
    found: list[str] = []
    for _, src in sources:
        if src.suspension and src.suspension not in found:
            found.append(src.suspension)
    suspension = ",".join(found) or "unknown"
    title = name or f"{suspension} {', '.join(ins)} -> {', '.join(outs)}"
    return Identified(
        document=observer.model_to_document(res.model, suspension=suspension, name=title),
        suspension=suspension,
        order=int(res.order),
        order_reason=str(res.order_reason),
        singular_values=[float(v) for v in res.singular_values],
        identified_from=[Path(label).stem for label, _ in sources],
        notes=notes,
        modes=[
            {
                "index": int(m.index),
                "frequency_hz": float(m.frequency_hz),
                "damping_ratio": float(m.damping_ratio),
            }
            for m in observer.mode_table(res.model)
        ],
    )


def identify_recordings(
    paths: Sequence[str | Path],
    inputs: Sequence[str],
    outputs: Sequence[str],
    *,
    mapping: Mapping[str, str] | None = None,
    **options: Any,
) -> Identified:
    """Open recording files (``mapping`` for foreign MCAP) and :func:`identify_sources`."""
    sources = [(Path(p).name, open_source(Path(p), mapping=mapping)) for p in paths]
    return identify_sources(sources, inputs, outputs, **options)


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

    def __init__(self, hub: Any) -> None:
        self.hub = hub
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
        if order is not None and order > self.hub.settings.max_model_order:
            raise InvalidInputError(
                f"order {order} is above this server's limit of {self.hub.settings.max_model_order}"
            )
        summaries = [self.hub.recordings.get(r) for r in recordings]
        common = set(summaries[0]["signals"])
        for s in summaries[1:]:
            common &= set(s["signals"])
        d_in, d_out = default_signals(sorted(common))
        ins = list(inputs) if inputs else d_in
        outs = list(outputs) if outputs else d_out
        missing = [s for s in (*ins, *outs) if s not in common]
        if missing:
            raise InvalidInputError(f"not every recording has the signals {', '.join(missing)}")
        if not ins or not outs:
            raise InvalidInputError("say which signals are inputs and which are outputs")
        paths = [str(self.hub.recordings.path(r)) for r in recordings]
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
            entry = self.hub.models.add(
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
