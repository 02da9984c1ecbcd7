"""The one identification service: ``observer.n4sid`` on recordings, for CLI and server.

:func:`identify_sources` is the whole path from recordings to a model document; the
``modescope identify`` command (:mod:`server.cli`) and the server's identification jobs
(:mod:`server.services.identify`) both call it, so the same recordings give the same
model and the same inputs the same refusal.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

import observer
import recordings
from observer import FloatArray

from .errors import InvalidInputError, ServiceError
from .sources import SignalSource, open_source

__all__ = [
    "USER_ERRORS",
    "Identified",
    "default_signals",
    "identify_recordings",
    "identify_sources",
    "user_error",
]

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
