"""The pipeline's streaming buffers: a ring of samples, and a decimating filter stage."""

from __future__ import annotations

import numpy as np
import scipy.signal
from numpy.typing import NDArray

__all__ = ["Ring", "Stage"]

FloatArray = NDArray[np.float64]


class Ring:
    """A fixed-capacity ring buffer of ``(n_channels, capacity)`` samples."""

    def __init__(self, n_channels: int, capacity: int) -> None:
        self.buf = np.zeros((n_channels, max(1, capacity)))
        self.count = 0
        self._w = 0

    def push(self, x: FloatArray) -> None:
        """Append ``x`` (n_channels, n)."""
        cap = self.buf.shape[1]
        n = x.shape[1]
        if n >= cap:
            self.buf[:] = x[:, -cap:]
            self._w = 0
        else:
            end = self._w + n
            if end <= cap:
                self.buf[:, self._w : end] = x
            else:
                k = cap - self._w
                self.buf[:, self._w :] = x[:, :k]
                self.buf[:, : n - k] = x[:, k:]
            self._w = end % cap
        self.count = min(cap, self.count + n)

    def last(self, n: int) -> FloatArray:
        """Return the most recent ``min(n, count)`` samples, oldest first."""
        n = min(n, self.count)
        cap = self.buf.shape[1]
        idx = (np.arange(self._w - n, self._w)) % cap
        return self.buf[:, idx]

    def clear(self) -> None:
        """Forget everything."""
        self.count = 0
        self._w = 0


class Stage:
    """Causal anti-alias filter and decimation by ``q``, streaming, plus a ring of output."""

    def __init__(self, n_channels: int, fs_in: float, q: int, keep_s: float) -> None:
        self.q = q
        self.fs = fs_in / q
        self.sos = (
            np.array(scipy.signal.butter(8, 0.4 * self.fs, btype="lowpass", fs=fs_in, output="sos"))
            if q > 1
            else None
        )
        self.n = n_channels
        self.zi: FloatArray | None = None
        self.phase = 0
        self.ring = Ring(n_channels, int(keep_s * self.fs) + 1)

    def push(self, x: FloatArray) -> FloatArray:
        """Filter and decimate ``x`` (n_channels, n); keep and return the output samples."""
        if self.sos is None:
            self.ring.push(x)
            return x
        if self.zi is None:
            self.zi = np.zeros((self.sos.shape[0], self.n, 2))
        # a private, writable copy of the sections: sosfilt refuses read-only ones
        y, self.zi = scipy.signal.sosfilt(self.sos, x, axis=1, zi=self.zi)
        out = y[:, self.phase :: self.q]
        self.phase = (self.phase - x.shape[1]) % self.q
        self.ring.push(out)
        return np.asarray(out)

    def reset(self) -> None:
        """Forget the filter state, the decimation phase and the ring (after a seek)."""
        self.zi = None
        self.phase = 0
        self.ring.clear()
