"""What a :class:`~server.services.pipeline.Pipeline` tells its session: frozen event types.

The events cross a process boundary (the session's worker), so they hold only plain,
picklable values: floats, ints, strings, tuples of them and nested lists for matrices
(``[re, im]`` rounded for the wire). The session dispatches on the type, never on a tag.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["BlockEvent", "BodeEvent", "Event", "NoDataEvent", "TrackEvent"]


@dataclass(frozen=True)
class BlockEvent:
    """One block of one model's observer.

    ``amplitude`` and ``velocity`` are the RMS of each tracked mode's two modal states
    over the block (in the order of the model's static mode table); ``nis`` the block's
    mean normalised innovation squared over ``n`` samples of ``p`` outputs; ``whiteness``
    the largest normalised innovation autocorrelation over the last ``whiteness_n``
    samples (NaN while too few); ``sensor_faults`` the faulty readouts ``(channel, reason)``
    (:mod:`server.services.sensor_check`).
    """

    t: float
    model: str
    amplitude: tuple[float, ...]
    velocity: tuple[float, ...]
    nis: float
    n: int
    p: int
    whiteness: float
    whiteness_n: int
    sensor_faults: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class TrackEvent:
    """One tracked estimate of one mode (``observer.track_modes`` over its window)."""

    t: float
    model: str
    mode: int
    frequency_hz: float
    frequency_sigma_hz: float
    fit_frequency_sigma_hz: float
    damping_ratio: float
    damping_sigma: float
    window_s: float
    method: str
    #: why the window gave no estimate (``observer.ModeEstimate.reason``), else empty
    reason: str = ""
    #: why the outputs alone were fitted (``observer.ModeEstimate.path``), else empty
    path: str = ""


@dataclass(frozen=True)
class BodeEvent:
    """A measured transfer-function matrix of one model, with the model's on the same grid.

    ``H`` and ``H_model`` are ``[re, im]`` nested lists ``(n_outputs, n_inputs, n_freq)``;
    ``coherence`` the multiple coherence of each output ``(n_outputs, n_freq)``.
    """

    t: float
    model: str
    freq_hz: list[float]
    H: list[Any]
    H_model: list[Any]
    coherence: list[list[float]]


@dataclass(frozen=True)
class NoDataEvent:
    """A block without data (a gap in the recording, or mostly non-finite samples)."""

    t: float


Event = BlockEvent | TrackEvent | BodeEvent | NoDataEvent
