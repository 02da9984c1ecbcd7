"""Tailing a recording still being written: scan what is new, yield its samples."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

import numpy as np

from observer import FloatArray, IntArray

from . import _mcap, _signals
from ._decode import Signal, stream_blocks
from ._files import map_growing
from ._layout import Layout, scan
from ._source import ChunkSource
from .errors import TruncatedRecordingError, UnknownSignalError
from .schema import SESSION_METADATA


def _signals_so_far(
    path: str, layout: Layout, mapping: Mapping[str, str], names: list[str]
) -> list[Signal]:
    """Return the asked signals once their channels have appeared, else an empty list."""
    session: dict[str, str] = {}
    for name, data in layout.metadata:
        if name == SESSION_METADATA:
            session.update(data)
    try:
        _, sigs, _ = _signals.resolve(path, layout.channels, session, mapping)
    except UnknownSignalError:
        return []  # a mapped topic has not appeared yet
    if not all(n in sigs for n in names):
        return []
    return [sigs[n] for n in names]


def follow(
    path: Path,
    mapping: Mapping[str, str],
    names: list[str],
    block_len: int | None,
    poll_s: float,
    idle_timeout_s: float,
    sleep: Callable[[float], None],
    from_start: bool,
) -> Iterator[tuple[FloatArray, FloatArray]]:
    """Yield what :meth:`recordings.Recording.follow` yields (see there)."""
    p = str(path)
    layout = Layout()
    done = 0  # chunks already yielded
    skip_existing = not from_start
    idle = 0.0
    size = -1
    start_ns: int | None = None
    while True:
        buf = map_growing(path)  # only the new pages are touched
        if len(buf) != size:
            size = len(buf)
            idle = 0.0
            if len(buf) >= 8:
                _mcap.check_magic(buf, p)
                layout.damage = None
                scan(buf, p, layout, salvage=True)
                if layout.damage is not None and not isinstance(
                    layout.damage, TruncatedRecordingError
                ):
                    raise layout.damage
            if skip_existing:
                done = len(layout.chunks)
                skip_existing = False
            new = layout.chunks[done:]
            sigs = _signals_so_far(p, layout, mapping, names) if new else []
            if sigs:
                if start_ns is None:
                    start_ns = int(layout.start_ns or 0)
                t0 = start_ns
                done = len(layout.chunks)
                view = Layout(schemas=layout.schemas, channels=layout.channels, chunks=new)
                source = ChunkSource(buf, p, view, salvage=False, start_ns=t0)

                def rel(t_ns: IntArray, t0: int = t0) -> FloatArray:
                    return np.asarray((t_ns - t0) * 1e-9, dtype=np.float64)

                chunks = source.decoded(sigs, None, None)
                yield from stream_blocks(sigs, block_len or 1 << 62, chunks, rel)
            if layout.complete:
                return
        elif idle >= idle_timeout_s:
            return
        sleep(poll_s)
        idle += poll_s
