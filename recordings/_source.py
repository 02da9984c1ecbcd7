"""The chunks of an opened recording, walked and decoded, with damage kept for salvage."""

from __future__ import annotations

from collections.abc import Iterator
from operator import itemgetter
from typing import Any

import numpy as np

from . import _mcap
from ._decode import BadMessageError, ChannelData, FieldKey, Origin, Signal, decode, loads_one
from ._layout import Layout
from ._mcap import Buffer, ChunkRef, Slots
from .errors import RecordingError


class ChunkSource:
    """Walks the chunks of ``layout`` in ``buf``; with ``salvage`` stops at damage.

    ``damage`` is the first damage met (reading stops before it); ``closed`` refuses
    further reading.
    """

    def __init__(
        self, buf: Buffer, path: str, layout: Layout, *, salvage: bool, start_ns: int
    ) -> None:
        self.buf = buf
        self.path = path
        self.layout = layout
        self.salvage = salvage
        self.origin = Origin(path, start_ns)
        self.damage: RecordingError | None = layout.damage
        self.closed = False

    def refs(self, t_lo: int | None, t_hi: int | None) -> list[ChunkRef]:
        """Return the chunks that may hold messages in ``[t_lo, t_hi)`` (ns; None: open)."""
        if self.closed:
            raise RecordingError(f"{self.path}: the recording is closed")
        return [
            r
            for r in self.layout.chunks
            if (t_lo is None or r.end_ns >= t_lo) and (t_hi is None or r.start_ns < t_hi)
        ]

    def walk(
        self, channels: set[int], t_lo: int | None, t_hi: int | None
    ) -> Iterator[tuple[ChunkRef, Slots]]:
        """Yield, chunk by chunk, the raw (times, bodies) of the wanted channels."""
        for ref in self.refs(t_lo, t_hi):
            slots: Slots = {c: ([], []) for c in channels}
            try:
                data = _mcap.chunk_data(self.buf, self.path, ref)
                _mcap.walk_chunk(data, self.path, ref.offset, slots)
            except RecordingError as exc:
                if not self.salvage:
                    raise
                self.damage = self.damage or exc
                return
            yield ref, slots

    def first_times(self, channel: int, n_chunks: int = 4, enough: int = 64) -> list[int]:
        """Log times of one channel from the first chunks (for a sample-rate guess)."""
        times: list[int] = []
        for ref in self.layout.chunks[:n_chunks]:
            slot: Slots = {channel: ([], [])}
            try:
                data = _mcap.chunk_data(self.buf, self.path, ref)
                _mcap.walk_chunk(data, self.path, ref.offset, slot)
            except RecordingError:
                break
            times.extend(slot[channel][0])
            if len(times) > enough:
                break
        return times

    def decoded(
        self, sigs: list[Signal], t_lo: int | None, t_hi: int | None
    ) -> Iterator[dict[int, ChannelData]]:
        """Yield per chunk: channel -> (times, {field path: values}), time-windowed."""
        fields: dict[int, list[FieldKey]] = {}
        topics: dict[int, str] = {}
        for s in sigs:
            fl = fields.setdefault(s.channel, [])
            if s.path not in fl:
                fl.append(s.path)
            topics[s.channel] = s.topic
        origin = self.origin
        for ref, slots in self.walk(set(fields), t_lo, t_hi):
            out: dict[int, ChannelData] = {}
            stop_ns: int | None = None
            for ch, (times, bodies) in slots.items():
                try:
                    values = decode(bodies, fields[ch], times, origin, topics[ch], ref.offset)
                except BadMessageError as bad:
                    if not self.salvage:
                        raise bad.error from None
                    self.damage = self.damage or bad.error
                    stop_ns = bad.t_ns if stop_ns is None else min(stop_ns, bad.t_ns)
                    values = decode(
                        bodies[: bad.index], fields[ch], times[: bad.index], origin, topics[ch], 0
                    )
                    times = times[: bad.index]
                out[ch] = (np.asarray(times, dtype=np.int64), values)
            if stop_ns is not None:
                for ch, (t, values) in list(out.items()):
                    keep = t < stop_ns
                    out[ch] = (t[keep], {k: v[keep] for k, v in values.items()})
            if t_lo is not None or t_hi is not None:
                for ch, (t, values) in list(out.items()):
                    keep = np.ones(t.shape, dtype=bool)
                    if t_lo is not None:
                        keep &= t >= t_lo
                    if t_hi is not None:
                        keep &= t < t_hi
                    if not keep.all():
                        out[ch] = (t[keep], {k: v[keep] for k, v in values.items()})
            yield out
            if stop_ns is not None:
                return

    def alarms(self, channels: set[int], topic: str) -> list[dict[str, Any]]:
        """Return the ``alarm`` objects logged on ``channels``, with ``t_ns``, in time order."""
        out: list[tuple[int, dict[str, Any]]] = []
        for ref, slots in self.walk(channels, None, None):
            for ch in channels:
                times, bodies = slots[ch]
                for t, b in zip(times, bodies, strict=True):
                    obj = loads_one(b, self.origin, topic, t, ref.offset)
                    alarm = obj.get("alarm") if isinstance(obj, dict) else None
                    if isinstance(alarm, dict):
                        out.append((t, {**alarm, "t_ns": t}))
        out.sort(key=itemgetter(0))
        return [a for _, a in out]
