"""A live session's ingest frames gathered into the observer's blocks.

An ingest client sends frames of any length (the fleet bench 0.1 s, 5 samples at 50 Hz).
Handing each frame to the worker cost a process round trip and an observer block of 5
samples per frame: 200 round trips and 200 ``modes``/``health``/trend frames a second for
20 suspensions, which a 2-core machine could not keep up with. The frames are gathered
here, on the event loop, and only whole blocks of ``block_n`` samples go to the worker, as
a replay's do (the NIS band and the whiteness of a block then mean the same in both).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from observer import FloatArray

from .errors import InvalidInputError

__all__ = ["LiveBuffer", "live_models"]


class LiveBuffer:
    """Samples of ``signals`` waiting for a whole block of ``block_n`` samples."""

    def __init__(self, signals: Sequence[str], block_n: int) -> None:
        if block_n < 1:
            raise ValueError(f"block_n must be at least 1, got {block_n}")
        self.signals = tuple(signals)
        self.block_n = int(block_n)
        self._parts: list[FloatArray] = []
        self._n = 0

    @property
    def pending_n(self) -> int:
        """Samples per signal received and not yet handed out in a block."""
        return self._n

    def add(self, frame: Mapping[str, Sequence[float]]) -> FloatArray | None:
        """Append one ingest frame; return the whole blocks now complete, if any.

        Returns
        -------
        blocks : (n_signals, k * block_n) array or None
            The rows in the order of :attr:`signals`; the rest stays for the next frame.

        Raises
        ------
        InvalidInputError
            When the frame lacks a signal or its signals differ in length.
        """
        missing = [s for s in self.signals if s not in frame]
        if missing:
            raise InvalidInputError(f"the ingest frame lacks the signals {', '.join(missing)}")
        try:
            arrs = [np.asarray(frame[s], dtype=np.float64) for s in self.signals]
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"an ingest signal is not a list of numbers: {exc}") from None
        if any(a.ndim != 1 for a in arrs) or len({a.size for a in arrs}) > 1:
            raise InvalidInputError("every signal of an ingest frame must have the same length")
        if not arrs or arrs[0].size == 0:
            return None
        self._parts.append(np.vstack(arrs))
        self._n += arrs[0].size
        whole = (self._n // self.block_n) * self.block_n
        if whole == 0:
            return None
        data = np.hstack(self._parts) if len(self._parts) > 1 else self._parts[0]
        rest = data[:, whole:]
        self._parts = [rest] if rest.shape[1] else []
        self._n = rest.shape[1]
        return np.ascontiguousarray(data[:, :whole])


def live_models(
    summaries: Iterable[Mapping[str, Any]],
    suspension: str,
    signals: Sequence[str],
    sample_rate_hz: float,
) -> list[str]:
    """Ids of the stored models a live stream of ``suspension`` can run.

    A model fits when it is of ``suspension``, every input and output it reads is among
    the frames' ``signals`` and it runs at the frames' rate. A live session without one
    would take frames and observe nothing (it was answered ``ok`` on every frame), so
    none fitting is an InvalidInputError that says what to change.
    """
    own = [m for m in summaries if m.get("suspension") == suspension]
    have = set(signals)
    ids = [
        str(m["id"])
        for m in own
        if set(m.get("inputs", [])) | set(m.get("outputs", [])) <= have
        and abs(float(m.get("sample_rate_hz", sample_rate_hz)) - sample_rate_hz) < 1e-6
    ]
    if ids:
        return ids
    head = f"no model of suspension {suspension!r} matches the ingest frames"
    if not own:
        raise InvalidInputError(
            f"{head}: none is stored; identify one from a recording of {suspension} "
            "(modescope identify, or POST /api/identifications) or upload one "
            "(POST /api/models), then send the frames again"
        )
    sent = ", ".join(sorted(have))
    by_signals = [m for m in own if set(m.get("inputs", [])) | set(m.get("outputs", [])) <= have]
    if not by_signals:
        reads = "; ".join(
            f"{m['id']} reads {', '.join([*m.get('inputs', []), *m.get('outputs', [])])}"
            for m in own[:3]
        )
        raise InvalidInputError(
            f"{head}: the frames carry {sent}, but {reads}; name the signals as the model "
            "does, or upload a model of these signals"
        )
    rates = ", ".join(sorted({f"{float(m['sample_rate_hz']):g} Hz" for m in by_signals}))
    raise InvalidInputError(
        f"{head}: its models of these signals run at {rates}, the frames at "
        f"{sample_rate_hz:g} Hz; send the frames at the model's rate or upload a model "
        "identified at this one"
    )
