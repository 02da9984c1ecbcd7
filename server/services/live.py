"""A live session's ingest frames gathered into the observer's blocks.

An ingest client sends frames of any length (the fleet bench 0.1 s, 5 samples at 50 Hz).
Handing each frame to the worker cost a process round trip and an observer block of 5
samples per frame: 200 round trips and 200 ``modes``/``health``/trend frames a second for
20 suspensions, which a 2-core machine could not keep up with. The frames are gathered
here, on the event loop, and only whole blocks of ``block_n`` samples go to the worker, as
a replay's do (the NIS band and the whiteness of a block then mean the same in both).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from observer import FloatArray

from .errors import InvalidInputError

__all__ = ["LiveBuffer"]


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
