"""From segments at their own rates to blocks on one grid at the monitor's rate.

Per channel: sort, refuse overlaps, join what touches; decimate each run with a
polyphase anti-aliasing filter onto the grid of the target rate anchored at an integer
GPS second; keep only the grid samples where every channel has data (so a gap of one
channel is a gap of the recording, and never bridged).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.signal import firwin, resample_poly

from ..errors import ArchiveError, NoDataError, OverlappingSourcesError, SampleRateError
from ._sources import Segment

__all__ = ["Run", "crop", "decimate", "gps_text", "intersect", "join", "slice_runs"]

FloatArray = np.ndarray[Any, np.dtype[np.float64]]
Interval = tuple[int, int]
_HALF_TAPS = 10  # the anti-aliasing FIR reaches this many output samples to either side


def gps_text(t_ns: int) -> str:
    """Format GPS ns as seconds, to the ns where not whole (``1400000000.02``)."""
    sec, sub = divmod(int(t_ns), 1_000_000_000)
    return f"{sec}" if not sub else f"{sec}.{sub:09d}".rstrip("0")


@dataclass(frozen=True)
class Run:
    """One channel's samples on the target grid: sample ``k`` at grid index ``n0 + k``."""

    n0: int
    values: FloatArray

    @property
    def n1(self) -> int:
        """One past the last grid index."""
        return self.n0 + self.values.size


def join(segments: Sequence[Segment]) -> list[Segment]:
    """Sort one channel's segments, refuse overlaps, join those that touch at one rate.

    Raises
    ------
    OverlappingSourcesError
        Naming the channel, both files and the GPS span they share.
    """
    ordered = sorted(segments, key=lambda s: s.start_ns)
    out: list[Segment] = []
    for seg in ordered:
        if out:
            prev = out[-1]
            tol = round(0.5e9 / max(prev.sample_rate_hz, seg.sample_rate_hz))
            if seg.start_ns < prev.end_ns - tol:
                raise OverlappingSourcesError(
                    f"channel {seg.channel}: {prev.source} and {seg.source} both hold GPS "
                    f"{gps_text(seg.start_ns)} to {gps_text(min(prev.end_ns, seg.end_ns))}; "
                    "give each span once"
                )
            if abs(seg.start_ns - prev.end_ns) <= tol and seg.sample_rate_hz == prev.sample_rate_hz:
                out[-1] = Segment(
                    prev.channel,
                    prev.source if prev.source == seg.source else f"{prev.source}+{seg.source}",
                    prev.start_ns,
                    prev.sample_rate_hz,
                    np.concatenate([prev.values, seg.values]),
                )
                continue
        out.append(seg)
    return out


def _divisors(rate: float, target: float) -> str:
    r = round(rate)
    if r != rate:
        return ""
    ok = [d for d in range(1, r + 1) if r % d == 0 and r // d <= 1000]
    near = sorted(ok, key=lambda d: abs(math.log(d / target)))[:4]
    return f" (rates that divide {rate:g} Hz near it: {', '.join(f'{d:g}' for d in sorted(near))})"


def decimate(segment: Segment, target_hz: float, anchor_ns: int) -> Run | None:
    """Filter and decimate one segment onto the target grid.

    The grid is ``anchor_ns + n / target_hz``. The segment's rate must be an integer
    multiple ``q`` of the target; :func:`scipy.signal.resample_poly` with ``down=q``
    applies its zero-phase Kaiser-window FIR (anti-aliasing, cut-off at the new Nyquist
    frequency) and keeps every ``q``-th sample, so output sample ``k`` is the filtered
    value at input sample ``i0 + k q``. The 10 output samples nearest each end of a
    decimated segment (the filter's half-length) are not kept: there the filter would
    reach past the data. A segment already at the target rate is kept whole.

    Returns
    -------
    Run or None
        None when the segment holds no grid sample.

    Raises
    ------
    SampleRateError
        When the rate is not a multiple of the target, or the samples miss the grid.
    """
    rate = segment.sample_rate_hz
    q = round(rate / target_hz)
    where = f"{segment.source}: channel {segment.channel} at {rate:g} Hz"
    if q < 1 or abs(rate - q * target_hz) > 1e-9 * rate:
        raise SampleRateError(
            f"{where}: the rate is not an integer multiple of the target {target_hz:g} Hz, "
            f"so it cannot be decimated onto it{_divisors(rate, target_hz)}"
        )
    # Input samples since the anchor, m; the grid holds inputs with m % q == 0.
    m_f = (segment.start_ns - anchor_ns) * rate / 1e9
    m = round(m_f)
    if abs(m_f - m) > 1e-3:
        raise SampleRateError(
            f"{where}: samples from GPS {gps_text(segment.start_ns)} fall between the "
            f"{target_hz:g} Hz grid's times (multiples of 1/{target_hz:g} s after an integer "
            "GPS second)"
        )
    i0 = (-m) % q
    x = segment.values[i0:]
    if not x.size:
        return None
    if q == 1:
        return Run((m + i0) // q, x.copy())
    y = _filter_down(x, q)
    return Run((m + i0) // q + _HALF_TAPS, y) if y.size else None


def _filter_down(x: FloatArray, q: int) -> FloatArray:
    """Anti-alias and keep every ``q``-th sample where the filter lies inside the data.

    The filter is resample_poly's own default, made explicit so its reach is known: a
    Kaiser-window (beta 5) low-pass FIR of ``2 * 10 q + 1`` taps cut off at the new
    Nyquist frequency (``scipy.signal.firwin``). Output ``k`` (input ``k q``) is written
    only when all its taps fall on samples, ``10 <= k <= (n - 1 - 10 q) / q``: any padding
    beyond the data (zeros, a constant, a reflection) bends the samples next to a gap by
    a few percent when the signal has power near the new Nyquist frequency.
    """
    half = _HALF_TAPS * q
    last = (x.size - 1 - half) // q
    if last < _HALF_TAPS:
        return np.zeros(0)
    taps = firwin(2 * half + 1, 1.0 / q, window=("kaiser", 5.0))
    # scipy documents window as "string, tuple, or array_like"; scipy-stubs omit arrays.
    y = resample_poly(x, 1, q, window=taps)  # type: ignore[call-overload]
    return np.asarray(y[_HALF_TAPS : last + 1], dtype=np.float64)


def _intersect_two(a: Sequence[Interval], b: Sequence[Interval]) -> list[Interval]:
    out: list[Interval] = []
    i = j = 0
    while i < len(a) and j < len(b):
        lo = max(a[i][0], b[j][0])
        hi = min(a[i][1], b[j][1])
        if lo < hi:
            out.append((lo, hi))
        if a[i][1] < b[j][1]:
            i += 1
        else:
            j += 1
    return out


def intersect(runs: Mapping[str, Sequence[Run]]) -> list[Interval]:
    """Grid intervals ``[n0, n1)`` where every channel has a run."""
    spans: list[Interval] | None = None
    for rs in runs.values():
        mine = sorted((r.n0, r.n1) for r in rs)
        spans = mine if spans is None else _intersect_two(spans, mine)
    return spans or []


def crop(
    spans: Sequence[Interval],
    anchor_ns: int,
    target_hz: float,
    start_ns: int | None,
    end_ns: int | None,
    coverage: str,
) -> list[Interval]:
    """Keep the parts of ``spans`` within ``[start_ns, end_ns)`` (GPS ns).

    Raises
    ------
    NoDataError
        When nothing is left, naming the span asked for and what each channel covers.
    """
    lo = -(2**62) if start_ns is None else math.ceil((start_ns - anchor_ns) * target_hz / 1e9)
    hi = 2**62 if end_ns is None else math.ceil((end_ns - anchor_ns) * target_hz / 1e9)
    out = [(max(a, lo), min(b, hi)) for a, b in spans if max(a, lo) < min(b, hi)]
    if not out:
        asked = (
            "the sources"
            if start_ns is None and end_ns is None
            else f"GPS {'-inf' if start_ns is None else gps_text(start_ns)} to "
            f"{'+inf' if end_ns is None else gps_text(end_ns)}"
        )
        raise NoDataError(f"{asked}: no sample where every mapped channel has data; {coverage}")
    return out


def slice_runs(runs: Sequence[Run], span: Interval) -> FloatArray:
    """Return the samples of one channel's runs over ``span`` (inside one run, by construction)."""
    for r in runs:
        if r.n0 <= span[0] and span[1] <= r.n1:
            return r.values[span[0] - r.n0 : span[1] - r.n0]
    raise ArchiveError(f"internal: span {span} is not inside one run")  # pragma: no cover
