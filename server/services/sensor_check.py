"""Readout faults that would fool the tracker: a dead, saturated or stepping sensor.

A Kalman observer and a mode tracker take their readouts at face value. A dead LVDT
(a constant, often zero), a saturated one (flat tops at the ADC's or the coil driver's
rail) or one whose offset jumps feed them data no mode of the plant produces: the tracked
frequencies and dampings of every mode that sensor sees are then garbage, and a drift
alarm raised on them would blame the suspension for the readout. :class:`SensorCheck`
looks at each block of each output channel for three signatures:

- **flat line**: at least ``flat_share`` of the block's successive samples are equal
  (a real readout's noise makes every sample differ; a dead or disconnected channel,
  or a frozen acquisition, repeats its value);
- **clipping**: the block's largest (or smallest) value is held for runs of at least
  ``clip_run`` samples and ``clip_share`` of the block (a continuous signal touches its
  extreme once per peak; a saturated one sits on the rail);
- **step**: one sample-to-sample jump larger than ``step_factor`` times the channel's
  typical jump (the median absolute difference, averaged over past blocks; the block
  boundary counts too), i.e. far beyond what the readout's noise and the suspension's
  motion at the sample rate allow.

A channel found faulty stays faulty for ``memory_s`` (a clipped signal shows flat tops
only at its peaks, a 0.4 Hz mode's every 1.2 s, so single blocks of 1 s may miss them):
the verdict of a block is the set of channels with a fault within the last ``memory_s``.
Non-finite samples are not judged here (the pipeline reports them as missing data).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from observer import FloatArray

__all__ = ["SensorCheck", "SensorFault"]


@dataclass(frozen=True)
class SensorFault:
    """One channel's fault: its name, what was seen, and when (session time, s)."""

    channel: str
    reason: str
    t_s: float


def _longest_true_run(mask: np.ndarray) -> int:
    """Length of the longest run of True in a 1-D boolean array."""
    if not mask.any():
        return 0
    padded = np.concatenate(([False], mask, [False]))
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return int(np.max(edges[1::2] - edges[::2]))


@dataclass
class SensorCheck:
    """Flat-line, clipping and step detection per output channel, block by block.

    Parameters
    ----------
    channels : sequence of str
        Names of the checked rows of each block, in order.
    flat_share : float
        Share of equal successive samples that makes a flat line.
    clip_run : int
        Samples a run at the block's extreme must last to count as clipping.
    clip_share : float
        Share of the block's samples at the extreme that makes clipping.
    step_factor : float
        A jump this many times the typical absolute difference is a step.
    memory_s : float
        How long a fault keeps its channel faulty, s.
    """

    channels: Sequence[str]
    flat_share: float = 0.9
    clip_run: int = 3
    clip_share: float = 0.02
    step_factor: float = 15.0
    memory_s: float = 60.0
    _scale: list[float] = field(default_factory=list)
    _last: list[float] = field(default_factory=list)
    _faults: dict[str, SensorFault] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.channels)
        self._scale = [math.nan] * n
        self._last = [math.nan] * n

    def reset(self) -> None:
        """Forget the channels' history (the session was sought)."""
        self.__post_init__()
        self._faults.clear()

    def check(self, t_s: float, block: FloatArray) -> tuple[SensorFault, ...]:
        """Judge one block ``(n_channels, n_samples)`` ending at session time ``t_s``.

        Returns the channels faulty within the last ``memory_s`` (newest fault each),
        in the order of :attr:`channels`.
        """
        for i, name in enumerate(self.channels):
            reason = self._judge(i, np.asarray(block[i], dtype=np.float64))
            if reason is not None:
                self._faults[name] = SensorFault(name, reason, t_s)
        for name in [c for c, f in self._faults.items() if t_s - f.t_s > self.memory_s]:
            del self._faults[name]
        return tuple(self._faults[c] for c in self.channels if c in self._faults)

    def _judge(self, i: int, x: FloatArray) -> str | None:
        """Return why channel ``i`` is faulty over this block, or None."""
        x = x[np.isfinite(x)]
        if x.size == 0:
            return None
        prev = self._last[i]
        self._last[i] = float(x[-1])
        d = np.diff(np.concatenate(([prev], x)) if math.isfinite(prev) else x)
        if d.size < 4:
            return None
        same = d == 0.0
        if same.mean() >= self.flat_share:
            return f"flat line: reads {x[-1]:.6g} constantly (dead or disconnected)"
        top, bottom = float(x.max()), float(x.min())
        tol = 1e-9 * max(abs(top), abs(bottom), 1e-300)
        for rail, at in (("upper", np.abs(x - top) <= tol), ("lower", np.abs(x - bottom) <= tol)):
            if at.sum() >= max(self.clip_run, self.clip_share * x.size) and (
                _longest_true_run(at) >= self.clip_run
            ):
                value = top if rail == "upper" else bottom
                return f"clipping: flat tops at {value:.6g} (saturated at its {rail} rail)"
        ad = np.abs(d[~same]) if (~same).any() else np.abs(d)
        med = float(np.median(ad))
        scale = self._scale[i]
        # the typical jump of past blocks, else of this one (one step does not move a median)
        ref = scale if math.isfinite(scale) else med
        big = float(np.max(np.abs(d)))
        if ref > 0 and big > self.step_factor * ref:
            return (
                f"step: jumped by {big:.3g} in one sample, {big / ref:.0f} times its typical "
                "sample-to-sample change"
            )
        if med > 0:
            self._scale[i] = med if not math.isfinite(scale) else 0.9 * scale + 0.1 * med
        return None
