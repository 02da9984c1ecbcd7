"""Messages to arrays: JSON bodies parsed in one C-level pass, columns taken by field.

The bodies of a channel in a chunk are parsed with ``orjson`` in one ``map``, and each
field is taken as a column with ``itemgetter``, its type checked. (Stripping the keys and
parsing the numbers as one flat array was measured slower here, and it could not tell a
reordered body from a good one.) Signals of several topics are then put on one time axis.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from operator import itemgetter
from typing import Any

import numpy as np
import orjson

from observer import FloatArray, IntArray

from .errors import InvalidMessageError, RecordingError, SchemaMismatchError

FieldKey = tuple[str, ...]
ChannelData = tuple[IntArray, dict[FieldKey, FloatArray]]


@dataclass(frozen=True)
class Signal:
    """A readable signal: its name, channel id, topic and field path in the body."""

    name: str
    channel: int
    topic: str
    path: FieldKey


class BadMessageError(Exception):
    def __init__(self, error: RecordingError, index: int, t_ns: int) -> None:
        super().__init__(str(error))
        self.error = error
        self.index = index
        self.t_ns = t_ns


@dataclass(frozen=True)
class Origin:
    """Where messages come from, for errors: the file and the recording's start."""

    path: str
    start_ns: int


def _where(rec: Origin, topic: str, t_ns: int, chunk_offset: int) -> str:
    return (
        f"{rec.path}: message on {topic} at t = {(t_ns - rec.start_ns) * 1e-9:.6g} s "
        f"(log time {t_ns} ns, chunk at byte {chunk_offset})"
    )


def loads_one(body: bytes, rec: Origin, topic: str, t_ns: int, chunk_offset: int) -> Any:
    try:
        return orjson.loads(body)
    except orjson.JSONDecodeError as exc:
        raise InvalidMessageError(
            f"{_where(rec, topic, t_ns, chunk_offset)} is not valid JSON: {exc}"
        ) from None


def decode(
    bodies: list[bytes],
    keys: list[FieldKey],
    times: list[int],
    rec: Origin,
    topic: str,
    chunk_offset: int,
) -> dict[FieldKey, FloatArray]:
    if not bodies:
        return {k: np.zeros(0) for k in keys}
    try:
        objs = list(map(orjson.loads, bodies))  # one C-level pass; orjson beats bulk tricks
    except orjson.JSONDecodeError:
        for i, b in enumerate(bodies):
            try:
                orjson.loads(b)
            except orjson.JSONDecodeError as exc:
                err: RecordingError = InvalidMessageError(
                    f"{_where(rec, topic, times[i], chunk_offset)} is not valid JSON: {exc}"
                )
                raise BadMessageError(err, i, times[i]) from None
        raise InvalidMessageError(f"{rec.path}: a message on {topic} is not valid JSON") from None
    out: dict[FieldKey, FloatArray] = {}
    for key in keys:
        getter: Callable[[Any], Any]
        getter = itemgetter(key[0]) if len(key) == 1 else _nested(key)
        try:
            col = list(map(getter, objs))
            kinds = set(map(type, col))
            if not kinds <= {float, int}:
                raise TypeError
        except (KeyError, TypeError, IndexError):
            i = _first_bad(objs, getter)
            what = ".".join(key)
            err = SchemaMismatchError(
                f"{_where(rec, topic, times[i], chunk_offset)} has no numeric field {what!r}"
                f" (its keys: {', '.join(map(str, objs[i])) if isinstance(objs[i], dict) else '-'})"
            )
            raise BadMessageError(err, i, times[i]) from None
        out[key] = np.asarray(col, dtype=np.float64)
    return out


def _nested(key: FieldKey) -> Callable[[Any], Any]:
    def get(obj: Any) -> Any:
        for k in key:
            obj = obj[k]
        return obj

    return get


def _first_bad(objs: list[Any], getter: Callable[[Any], Any]) -> int:
    for i, o in enumerate(objs):
        try:
            v = getter(o)
        except (KeyError, TypeError, IndexError):
            return i
        if type(v) not in (float, int):
            return i
    return 0


def align(sigs: list[Signal], merged: Mapping[int, ChannelData]) -> tuple[IntArray, FloatArray]:
    """Put the signals on one time axis: shared timestamps, NaN where a topic lacks one."""
    chans = list(dict.fromkeys(s.channel for s in sigs))
    sorted_: dict[int, ChannelData] = {}
    for ch in chans:
        t, vals = merged[ch]
        if t.size > 1 and np.any(np.diff(t) < 0):
            order = np.argsort(t, kind="stable")
            t = t[order]
            vals = {k: v[order] for k, v in vals.items()}
        sorted_[ch] = (t, vals)
    first = sorted_[chans[0]][0]
    if all(np.array_equal(sorted_[c][0], first) for c in chans[1:]):
        t_all = first
        data = np.empty((len(sigs), t_all.size))
        for i, s in enumerate(sigs):
            data[i] = sorted_[s.channel][1][s.path]
        return t_all, data
    t_all = np.unique(np.concatenate([sorted_[c][0] for c in chans]))
    data = np.full((len(sigs), t_all.size), np.nan)
    for i, s in enumerate(sigs):
        t, vals = sorted_[s.channel]
        idx = np.searchsorted(t_all, t)
        data[i, idx] = vals[s.path]  # for a duplicate timestamp the last sample wins
    return t_all, data


def merge(sigs: list[Signal], ch: int, parts: list[ChannelData]) -> ChannelData:
    """Concatenate the pieces of one channel's data (the fields the signals read)."""
    keys = {s.path for s in sigs if s.channel == ch}
    if not parts:
        return np.zeros(0, dtype=np.int64), {k: np.zeros(0) for k in keys}
    t = np.concatenate([p[0] for p in parts])
    return t, {k: np.concatenate([p[1][k] for p in parts]) for k in keys}


def stream_blocks(
    sigs: list[Signal],
    block_len: int,
    chunks: Iterator[dict[int, ChannelData]],
    rel: Callable[[IntArray], FloatArray],
) -> Iterator[tuple[FloatArray, FloatArray]]:
    """Yield ``(t_s, data)`` blocks of ``block_len`` samples from decoded chunks.

    Samples are held back until every channel has reached their time, so blocks equal
    the matching slices of a whole read even when topics sit in different chunks.
    """
    pending: dict[int, list[ChannelData]] = {s.channel: [] for s in sigs}
    out_t: list[IntArray] = []
    out_d: list[FloatArray] = []
    n_out = 0

    def emit(final: bool) -> Iterator[tuple[FloatArray, FloatArray]]:
        nonlocal n_out
        merged: dict[int, ChannelData] = {}
        horizon: int | None = None
        for ch, lst in pending.items():
            t, _ = merged[ch] = merge(sigs, ch, lst)
            last = int(t.max()) if t.size else None
            if not final:
                if last is None:
                    return
                horizon = last if horizon is None else min(horizon, last)
        ready: dict[int, ChannelData] = {}
        for ch, (t, vals) in merged.items():
            if final or horizon is None:
                ready[ch] = (t, vals)
                pending[ch] = []
            else:
                now = t <= horizon
                ready[ch] = (t[now], {k: v[now] for k, v in vals.items()})
                rest = ~now
                pending[ch] = (
                    [(t[rest], {k: v[rest] for k, v in vals.items()})] if rest.any() else []
                )
        t_ns, data = align(sigs, ready)
        if t_ns.size:
            out_t.append(t_ns)
            out_d.append(data)
            n_out += t_ns.size
        while n_out >= block_len or (final and n_out):
            t_all = np.concatenate(out_t)
            d_all = np.concatenate(out_d, axis=1)
            k = min(block_len, t_all.size)
            yield rel(t_all[:k]), d_all[:, :k]
            out_t[:] = [t_all[k:]] if k < t_all.size else []
            out_d[:] = [d_all[:, k:]] if k < t_all.size else []
            n_out = t_all.size - k

    for chunk in chunks:
        for ch, cd in chunk.items():
            pending[ch].append(cd)
        yield from emit(final=False)
    yield from emit(final=True)
