"""Read recordings: the MCAP layout of the contract, or any JSON MCAP through a mapping.

The summary section gives the suspensions, signals, sample rate, start and duration
without reading a message. Reading walks the chunks in place (one ``struct`` unpack per
record), parses the bodies with ``orjson`` in one C-level ``map`` per channel and chunk,
and takes each field as a column with ``itemgetter``, checking its type. (Stripping the
keys and parsing the numbers as one flat array was measured slower here, and it could
not tell a reordered body from a good one.)
"""

from __future__ import annotations

import math
import mmap
import os
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path
from typing import Any, Literal

import numpy as np
import orjson

from observer import FloatArray, IntArray

from . import _mcap
from .errors import (
    InvalidMessageError,
    RecordingError,
    SchemaMismatchError,
    TimingWarning,
    TruncatedRecordingError,
    UnknownSignalError,
)
from .schema import ALARM_TOPIC, MODEL_MEDIA_TYPE, SESSION_METADATA, TOPICS

__all__ = [
    "Attachment",
    "Recording",
    "TimingIssue",
    "TimingReport",
    "open_recording",
]


@dataclass(frozen=True)
class Attachment:
    """An attachment of a recording (its data via :meth:`Recording.attachment`)."""

    name: str
    media_type: str
    log_time_ns: int
    create_time_ns: int
    size: int


@dataclass(frozen=True)
class TimingIssue:
    """One irregularity of a channel's timestamps.

    Attributes
    ----------
    kind : {"gap", "duplicate", "out_of_order"}
        A gap (more than 1.5 sample periods between consecutive samples), a repeated
        timestamp, or a timestamp earlier than the one before it.
    topic : str
        The channel's topic.
    t_s : float
        Time of the sample after which it occurs, s since the recording's start.
    duration_s : float
        The gap length (``gap``), zero (``duplicate``) or how far back the time jumps
        (``out_of_order``), s.
    """

    kind: Literal["gap", "duplicate", "out_of_order"]
    topic: str
    t_s: float
    duration_s: float

    def __str__(self) -> str:
        if self.kind == "gap":
            return f"{self.topic}: gap of {self.duration_s:.6g} s after t = {self.t_s:.6g} s"
        if self.kind == "duplicate":
            return f"{self.topic}: duplicate timestamp at t = {self.t_s:.6g} s"
        return (
            f"{self.topic}: timestamp goes back {self.duration_s:.6g} s after t = {self.t_s:.6g} s"
        )


@dataclass(frozen=True)
class TimingReport:
    """Gaps, duplicates and out-of-order timestamps of the channels read."""

    issues: tuple[TimingIssue, ...] = ()
    n_samples: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when every channel is regularly sampled."""
        return not self.issues

    def count(self, kind: str) -> int:
        """Return the number of issues of one kind."""
        return sum(1 for i in self.issues if i.kind == kind)

    def __str__(self) -> str:
        if self.ok:
            return "timing: regular"
        head = (
            f"timing: {self.count('gap')} gap(s), {self.count('duplicate')} duplicate(s), "
            f"{self.count('out_of_order')} out-of-order timestamp(s)"
        )
        shown = [f"  {i}" for i in self.issues[:10]]
        more = len(self.issues) - len(shown)
        return "\n".join([head, *shown] + ([f"  ... and {more} more"] if more > 0 else []))


@dataclass(frozen=True)
class _Signal:
    name: str
    channel: int
    topic: str
    path: tuple[str, ...]


_FieldKey = tuple[str, ...]
_ChannelData = tuple[IntArray, dict[_FieldKey, FloatArray]]


def open_recording(
    path: str | Path,
    *,
    mapping: Mapping[str, str] | None = None,
    salvage: bool = False,
) -> Recording:
    """Open an MCAP recording.

    Parameters
    ----------
    path : str or Path
        The file.
    mapping : mapping of str to str, optional
        Signal names for a foreign recording: ``{"xLvdt": "/foo/bar.position_x"}`` maps a
        signal to a ``topic.field`` path (nested fields by dots). Mapped names are added
        to (and take precedence over) the contract's own.
    salvage : bool
        Return every complete record before any damage instead of raising; the damage is
        then in :attr:`Recording.damage`. Also opens a file still being written.

    Returns
    -------
    Recording

    Raises
    ------
    NotARecordingError, TruncatedRecordingError, CorruptRecordingError
        For a damaged file (unless ``salvage``), naming the file and the byte offset.
    UnknownSignalError
        When a mapping path names no topic of the file.
    SchemaMismatchError
        When a mapped channel is not JSON encoded.
    OSError
        When the file cannot be read.
    """
    p = Path(path)
    buf = _map_file(p)
    layout = _mcap.read_layout(buf, str(p), salvage=salvage)
    return Recording(p, buf, layout, mapping=mapping, salvage=salvage)


_MAP_BYTES = 128 << 20


def _map_growing(path: Path) -> _mcap.Buffer:
    """Map a file that is being appended to (growth is safe under a map)."""
    with path.open("rb") as f:
        if os.fstat(f.fileno()).st_size == 0:
            return b""
        return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)


def _map_file(path: Path) -> _mcap.Buffer:
    """Return the file's bytes: read whole when small, memory-mapped when large.

    A map means opening touches only the summary's pages; it is kept for large files
    only because a file truncated in place under a live map faults the process (the
    writer unlinks before rewriting a path, so its own rewrites are safe).
    """
    with path.open("rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size < _MAP_BYTES:
            return f.read()
        return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)


class Recording:
    """An opened recording; see :func:`open_recording`.

    Attributes
    ----------
    path : Path
    suspensions : tuple of str
        From the ``modescope.session`` record, else from the topics.
    signals : tuple of str
        Readable signal names: field names (``xLvdt``), qualified (``WE/xLvdt``) when
        several suspensions share the file, plus the mapping's names.
    sample_rate_hz : float
        From the session record, else from the median timestamp step (NaN if unknown).
    start_ns, end_ns : int
        First and last message time, ns since the Unix epoch (0 for an empty file).
    duration_s : float
        ``(end_ns - start_ns) / 1e9`` plus one sample period.
    metadata : dict of str to str
        The ``modescope.session`` record (empty for a foreign recording).
    metadata_records : tuple of (name, dict)
        Every metadata record.
    attachments : tuple of Attachment
    message_count : int
    complete : bool
        True when the file has its footer (the writer closed it).
    damage : RecordingError or None
        With ``salvage``, the damage found so far (reading stops before it).
    """

    def __init__(
        self,
        path: Path,
        buf: _mcap.Buffer,
        layout: _mcap.Layout,
        *,
        mapping: Mapping[str, str] | None,
        salvage: bool,
    ) -> None:
        self.path = path
        self._buf = buf
        self._layout = layout
        self._salvage = salvage
        self._mapping = dict(mapping or {})
        self.damage: RecordingError | None = layout.damage
        self.complete = layout.complete
        self.metadata_records = tuple(layout.metadata)
        session: dict[str, str] = {}
        for name, data in layout.metadata:
            if name == SESSION_METADATA:
                session.update(data)
        self.metadata = session
        self.attachments = tuple(
            Attachment(a.name, a.media_type, a.log_time_ns, a.create_time_ns, a.size)
            for a in layout.attachments
        )
        self.message_count = int(layout.message_count or 0)
        self.start_ns = int(layout.start_ns or 0)
        self.end_ns = int(layout.end_ns if layout.end_ns is not None else self.start_ns)
        self._resolve_signals()
        self.sample_rate_hz = self._sample_rate()
        period = 1.0 / self.sample_rate_hz if self.sample_rate_hz > 0 else 0.0
        self.duration_s = (self.end_ns - self.start_ns) * 1e-9 + (
            period if self.message_count else 0.0
        )

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Release the file's memory map (reading afterwards raises RecordingError)."""
        if isinstance(self._buf, mmap.mmap):
            self._buf.close()
        self._buf = b""
        self._closed = True

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _check_open(self) -> None:
        if getattr(self, "_closed", False):
            raise RecordingError(f"{self.path}: the recording is closed")

    # ------------------------------------------------------------------ description
    def __repr__(self) -> str:
        return (
            f"Recording({str(self.path)!r}, suspensions={self.suspensions}, "
            f"signals={self.signals}, sample_rate_hz={self.sample_rate_hz:g}, "
            f"duration_s={self.duration_s:.6g})"
        )

    @property
    def topics(self) -> tuple[str, ...]:
        """Every channel topic of the file."""
        return tuple(sorted({c.topic for c in self._layout.channels.values()}))

    def _resolve_signals(self) -> None:
        layout = self._layout
        by_topic = {c.topic: c for c in layout.channels.values()}
        listed = self.metadata.get("suspension", "")
        suspensions = [s for s in listed.split(",") if s]
        native: dict[str, tuple[str, str, str]] = {}  # qualified -> (suspension, topic, field)
        for topic in sorted(by_topic):
            parts = topic.split("/")
            if len(parts) != 3 or parts[0]:
                continue
            for tl in TOPICS:
                if parts[2] == tl.suffix:
                    if parts[1] not in suspensions:
                        suspensions.append(parts[1])
                    for f in tl.fields:
                        native[f"{parts[1]}/{f}"] = (parts[1], topic, f)
        self.suspensions = tuple(suspensions)
        sigs: dict[str, _Signal] = {}
        public: list[str] = []
        single = len(self.suspensions) == 1
        for qual, (_, topic, f) in native.items():
            sig = _Signal(qual, by_topic[topic].id, topic, (f,))
            sigs[qual] = sig
            if single:
                sigs[f] = _Signal(f, sig.channel, topic, (f,))
                public.append(f)
            else:
                public.append(qual)
        for name, target in self._mapping.items():
            sigs[name] = self._map(name, target, by_topic)
            if name not in public:
                public.append(name)
        self._signals = sigs
        self.signals = tuple(public)

    def _map(self, name: str, target: str, by_topic: Mapping[str, _mcap.ChannelRec]) -> _Signal:
        best = ""
        for topic in by_topic:
            if target.startswith(topic + ".") and len(topic) > len(best):
                best = topic
        if not best:
            raise UnknownSignalError(
                f"{self.path}: mapping {name!r} -> {target!r}: no topic of the recording is a "
                f"prefix of it (topics: {', '.join(sorted(by_topic)) or 'none'})"
            )
        path = tuple(target[len(best) + 1 :].split("."))
        if not all(path):
            raise UnknownSignalError(f"{self.path}: mapping {name!r} -> {target!r}: empty field")
        ch = by_topic[best]
        if ch.message_encoding != "json":
            raise SchemaMismatchError(
                f"{self.path}: topic {best} is {ch.message_encoding!r} encoded; "
                "only json messages can be read"
            )
        return _Signal(name, ch.id, best, path)

    def _sample_rate(self) -> float:
        text = self.metadata.get("sample_rate_hz")
        if text is not None:
            try:
                fs = float(text)
            except ValueError:
                fs = math.nan
            if math.isfinite(fs) and fs > 0:
                return fs
        # A foreign recording: from the timestamps of the first signal's first chunks.
        if not self._signals or not self._layout.chunks:
            return math.nan
        sig = next(iter(self._signals.values()))
        times: list[int] = []
        for ref in self._layout.chunks[:4]:
            slot: dict[int, tuple[list[int], list[bytes]]] = {sig.channel: ([], [])}
            try:
                data = _mcap.chunk_data(self._buf, str(self.path), ref)
                _mcap.walk_chunk(data, str(self.path), ref.offset, slot)
            except RecordingError:
                break
            times.extend(slot[sig.channel][0])
            if len(times) > 64:
                break
        steps = np.diff(np.sort(np.asarray(times, dtype=np.int64)))
        steps = steps[steps > 0]
        if not steps.size:
            return math.nan
        return 1e9 / float(np.median(steps))

    def signal_topic(self, signal: str) -> str:
        """Return the ``topic.field`` path a signal is read from."""
        s = self._lookup([signal])[0]
        return s.topic + "." + ".".join(s.path)

    def _lookup(self, signals: str | Sequence[str]) -> list[_Signal]:
        names = [signals] if isinstance(signals, str) else list(signals)
        if not names:
            raise UnknownSignalError(f"{self.path}: no signals asked for")
        out = []
        for n in names:
            s = self._signals.get(n)
            if s is None:
                raise UnknownSignalError(
                    f"{self.path}: no signal {n!r} (signals: {', '.join(self.signals) or 'none'})"
                )
            out.append(s)
        return out

    # ------------------------------------------------------------------ attachments, alarms
    def attachment(self, name: str) -> bytes:
        """Return the data of the attachment called ``name``.

        Raises
        ------
        UnknownSignalError
            When there is no such attachment.
        CorruptRecordingError
            When its record is damaged.
        """
        self._check_open()
        for ref in self._layout.attachments:
            if ref.name == name:
                return _mcap.read_attachment(self._buf, str(self.path), ref)
        raise UnknownSignalError(
            f"{self.path}: no attachment {name!r} "
            f"(attachments: {', '.join(a.name for a in self.attachments) or 'none'})"
        )

    def model_document(self) -> dict[str, Any] | None:
        """Return the attached observer model document (the last JSON one), or None."""
        for a in reversed(self.attachments):
            if a.media_type == MODEL_MEDIA_TYPE:
                try:
                    doc = orjson.loads(self.attachment(a.name))
                except orjson.JSONDecodeError as exc:
                    raise InvalidMessageError(
                        f"{self.path}: attachment {a.name!r} is not valid JSON: {exc}"
                    ) from None
                if isinstance(doc, dict):
                    return doc
        return None

    def alarms(self) -> list[dict[str, Any]]:
        """Return the alarm transitions logged on ``/modescope/alarms``, in time order.

        Each is the logged ``alarm`` object plus ``t_ns`` (its log time).
        """
        chans = [c.id for c in self._layout.channels.values() if c.topic == ALARM_TOPIC]
        if not chans:
            return []
        out: list[tuple[int, dict[str, Any]]] = []
        for ref, slots in self._walk_chunks(set(chans), None, None):
            for ch in chans:
                times, bodies = slots[ch]
                for t, b in zip(times, bodies, strict=True):
                    obj = _loads_one(b, self, ALARM_TOPIC, t, ref.offset)
                    alarm = obj.get("alarm") if isinstance(obj, dict) else None
                    if isinstance(alarm, dict):
                        out.append((t, {**alarm, "t_ns": t}))
        out.sort(key=itemgetter(0))
        return [a for _, a in out]

    # ------------------------------------------------------------------ chunk walking
    def _chunk_refs(self, t_lo: int | None, t_hi: int | None) -> list[_mcap.ChunkRef]:
        self._check_open()
        return [
            r
            for r in self._layout.chunks
            if (t_lo is None or r.end_ns >= t_lo) and (t_hi is None or r.start_ns < t_hi)
        ]

    def _walk_chunks(
        self, channels: set[int], t_lo: int | None, t_hi: int | None
    ) -> Iterator[tuple[_mcap.ChunkRef, dict[int, tuple[list[int], list[bytes]]]]]:
        """Yield, chunk by chunk, the raw (times, bodies) of the wanted channels."""
        for ref in self._chunk_refs(t_lo, t_hi):
            slots: dict[int, tuple[list[int], list[bytes]]] = {c: ([], []) for c in channels}
            try:
                data = _mcap.chunk_data(self._buf, str(self.path), ref)
                _mcap.walk_chunk(data, str(self.path), ref.offset, slots)
            except RecordingError as exc:
                if not self._salvage:
                    raise
                self.damage = self.damage or exc
                return
            yield ref, slots

    def _decoded_chunks(
        self, sigs: list[_Signal], t_lo: int | None, t_hi: int | None
    ) -> Iterator[dict[int, _ChannelData]]:
        """Yield per chunk: channel -> (times, {field path: values}), time-windowed."""
        fields: dict[int, list[_FieldKey]] = {}
        topics: dict[int, str] = {}
        for s in sigs:
            fl = fields.setdefault(s.channel, [])
            if s.path not in fl:
                fl.append(s.path)
            topics[s.channel] = s.topic
        for ref, slots in self._walk_chunks(set(fields), t_lo, t_hi):
            out: dict[int, _ChannelData] = {}
            stop_ns: int | None = None
            for ch, (times, bodies) in slots.items():
                try:
                    values = _decode(bodies, fields[ch], times, self, topics[ch], ref.offset)
                except _BadMessageError as bad:
                    if not self._salvage:
                        raise bad.error from None
                    self.damage = self.damage or bad.error
                    stop_ns = bad.t_ns if stop_ns is None else min(stop_ns, bad.t_ns)
                    values = _decode(
                        bodies[: bad.index], fields[ch], times[: bad.index], self, topics[ch], 0
                    )
                    times = times[: bad.index]
                t = np.asarray(times, dtype=np.int64)
                out[ch] = (t, values)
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

    def _rel(self, t_ns: IntArray) -> FloatArray:
        return np.asarray((t_ns - self.start_ns) * 1e-9, dtype=np.float64)

    def _window(self, start_s: float | None, stop_s: float | None) -> tuple[int | None, int | None]:
        t_lo = None if start_s is None else self.start_ns + round(float(start_s) * 1e9)
        t_hi = None if stop_s is None else self.start_ns + round(float(stop_s) * 1e9)
        return t_lo, t_hi

    # ------------------------------------------------------------------ reading
    def read(
        self,
        signals: str | Sequence[str],
        start_s: float | None = None,
        stop_s: float | None = None,
        *,
        on_timing: Literal["warn", "ignore"] = "warn",
    ) -> tuple[FloatArray, FloatArray]:
        """Read signals into arrays.

        Parameters
        ----------
        signals : str or sequence of str
            Signal names (see :attr:`signals`).
        start_s, stop_s : float, optional
            Half-open time window ``[start_s, stop_s)``, s since :attr:`start_ns`.
        on_timing : {"warn", "ignore"}
            Emit a :class:`TimingWarning` when the samples read have gaps, duplicate or
            out-of-order timestamps (see :meth:`timing_report`).

        Returns
        -------
        t_s : (n_samples,) float array
            Sample times, s since :attr:`start_ns`, sorted. Gaps stay gaps (never bridged).
        data : (n_signals, n_samples) float array
            Where signals of different topics do not share a timestamp, the missing
            samples are NaN.

        Raises
        ------
        UnknownSignalError
            For a name not in :attr:`signals`.
        CorruptRecordingError, InvalidMessageError, SchemaMismatchError
            For damage met while reading (unless opened with ``salvage``).
        """
        sigs = self._lookup(signals)
        t_lo, t_hi = self._window(start_s, stop_s)
        parts: dict[int, list[_ChannelData]] = {s.channel: [] for s in sigs}
        for chunk in self._decoded_chunks(sigs, t_lo, t_hi):
            for ch, cd in chunk.items():
                parts[ch].append(cd)
        merged: dict[int, _ChannelData] = {}
        for ch, lst in parts.items():
            keys = {k for s in sigs if s.channel == ch for k in [s.path]}
            if lst:
                t = np.concatenate([p[0] for p in lst])
                vals = {k: np.concatenate([p[1][k] for p in lst]) for k in keys}
            else:
                t = np.zeros(0, dtype=np.int64)
                vals = {k: np.zeros(0) for k in keys}
            merged[ch] = (t, vals)
        if on_timing == "warn":
            report = self._report({s.topic: merged[s.channel][0] for s in sigs})
            if not report.ok:
                warnings.warn(f"{self.path}: {report}", TimingWarning, stacklevel=2)
        t_ns, data = _align(sigs, merged)
        return self._rel(t_ns), data

    def blocks(
        self,
        signals: str | Sequence[str],
        block_len: int,
        *,
        start_s: float | None = None,
        stop_s: float | None = None,
    ) -> Iterator[tuple[FloatArray, FloatArray]]:
        """Stream signals in blocks of ``block_len`` samples (the last may be shorter).

        The same numbers as :meth:`read`, chunk by chunk, in bounded memory.

        Yields
        ------
        t_s : (n,) float array
        data : (n_signals, n) float array
        """
        sigs = self._lookup(signals)
        if int(block_len) < 1:
            raise ValueError(f"block_len must be a positive number of samples, got {block_len}")
        t_lo, t_hi = self._window(start_s, stop_s)
        return self._blocks(sigs, int(block_len), self._decoded_chunks(sigs, t_lo, t_hi))

    def _blocks(
        self,
        sigs: list[_Signal],
        block_len: int,
        chunks: Iterator[dict[int, _ChannelData]],
    ) -> Iterator[tuple[FloatArray, FloatArray]]:
        pending: dict[int, list[_ChannelData]] = {s.channel: [] for s in sigs}
        out_t: list[IntArray] = []
        out_d: list[FloatArray] = []
        n_out = 0

        def emit(final: bool) -> Iterator[tuple[FloatArray, FloatArray]]:
            nonlocal n_out
            merged: dict[int, _ChannelData] = {}
            horizon: int | None = None
            for ch, lst in pending.items():
                keys = {s.path for s in sigs if s.channel == ch}
                if lst:
                    t = np.concatenate([p[0] for p in lst])
                    vals = {k: np.concatenate([p[1][k] for p in lst]) for k in keys}
                else:
                    t = np.zeros(0, dtype=np.int64)
                    vals = {k: np.zeros(0) for k in keys}
                merged[ch] = (t, vals)
                last = int(t.max()) if t.size else None
                if not final:
                    if last is None:
                        return
                    horizon = last if horizon is None else min(horizon, last)
            ready: dict[int, _ChannelData] = {}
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
            t_ns, data = _align(sigs, ready)
            if t_ns.size:
                out_t.append(t_ns)
                out_d.append(data)
                n_out += t_ns.size
            while n_out >= block_len or (final and n_out):
                t_all = np.concatenate(out_t)
                d_all = np.concatenate(out_d, axis=1)
                k = min(block_len, t_all.size)
                yield self._rel(t_all[:k]), d_all[:, :k]
                out_t[:] = [t_all[k:]] if k < t_all.size else []
                out_d[:] = [d_all[:, k:]] if k < t_all.size else []
                n_out = t_all.size - k

        for chunk in chunks:
            for ch, cd in chunk.items():
                pending[ch].append(cd)
            yield from emit(final=False)
        yield from emit(final=True)

    def follow(
        self,
        signals: str | Sequence[str],
        *,
        block_len: int | None = None,
        poll_s: float = 0.25,
        idle_timeout_s: float = 10.0,
        sleep: Callable[[float], None] = time.sleep,
        from_start: bool = True,
    ) -> Iterator[tuple[FloatArray, FloatArray]]:
        """Tail a recording still being written: yield its data as chunks appear.

        Starts at the beginning (or, with ``from_start=False``, with the first chunk
        written after the call, like ``tail -f``); maps the file every ``poll_s`` and yields
        the samples
        of each newly completed chunk. Ends when the writer closes the file (footer) or
        when the file has not grown for ``idle_timeout_s``.

        Parameters
        ----------
        signals : str or sequence of str
        block_len : int, optional
            Yield blocks of this many samples; by default whatever each poll brought.
        poll_s, idle_timeout_s : float
            Polling period and how long a silent file is waited for, s.
        sleep : callable
            Injected for tests.
        from_start : bool
            Yield what the file already holds first.

        Yields
        ------
        t_s : (n,) float array
            s since :attr:`start_ns`.
        data : (n_signals, n) float array
        """
        names = [signals] if isinstance(signals, str) else list(signals)
        return self._follow(names, block_len, poll_s, idle_timeout_s, sleep, from_start)

    def _follow(
        self,
        names: list[str],
        block_len: int | None,
        poll_s: float,
        idle_timeout_s: float,
        sleep: Callable[[float], None],
        from_start: bool,
    ) -> Iterator[tuple[FloatArray, FloatArray]]:
        path = str(self.path)
        layout = _mcap.Layout()
        done = 0  # chunks already yielded
        skip_existing = not from_start
        idle = 0.0
        size = -1
        start_ns: int | None = None
        while True:
            buf = _map_growing(self.path)  # only the new pages are touched
            if len(buf) != size:
                size = len(buf)
                idle = 0.0
                if len(buf) >= 8:
                    _mcap.check_magic(buf, path)
                    layout.damage = None
                    _mcap.scan(buf, path, layout, salvage=True)
                    if layout.damage is not None and not isinstance(
                        layout.damage, TruncatedRecordingError
                    ):
                        raise layout.damage
                if skip_existing:
                    done = len(layout.chunks)
                    skip_existing = False
                new = layout.chunks[done:]
                if new:
                    view = Recording(self.path, buf, layout, mapping=self._mapping, salvage=False)
                    if start_ns is None:
                        start_ns = view.start_ns
                    view.start_ns = start_ns
                    try:
                        sigs = view._lookup(names)
                    except UnknownSignalError:
                        sigs = []  # the channels have not appeared yet
                    if sigs:
                        done = len(layout.chunks)
                        view._layout = _mcap.Layout(
                            schemas=layout.schemas, channels=layout.channels, chunks=new
                        )
                        chunks = view._decoded_chunks(sigs, None, None)
                        yield from view._blocks(sigs, block_len or 1 << 62, chunks)
                if layout.complete:
                    return
            elif idle >= idle_timeout_s:
                return
            sleep(poll_s)
            idle += poll_s

    # ------------------------------------------------------------------ timing, checks
    def timing_report(self, signals: str | Sequence[str] | None = None) -> TimingReport:
        """Find gaps, duplicate and out-of-order timestamps (all signal channels by default).

        Reads only the message times, in file order, so out-of-order ones are seen.
        """
        sigs = self._lookup(signals) if signals is not None else list(self._signals.values())
        channels = {s.channel: s.topic for s in sigs}
        times: dict[int, list[int]] = {c: [] for c in channels}
        for _, slots in self._walk_chunks(set(channels), None, None):
            for ch in channels:
                times[ch].extend(slots[ch][0])
        return self._report({channels[c]: np.asarray(t, dtype=np.int64) for c, t in times.items()})

    def _report(self, times: Mapping[str, IntArray]) -> TimingReport:
        period_ns = 1e9 / self.sample_rate_hz if self.sample_rate_hz > 0 else math.inf
        issues: list[TimingIssue] = []
        for topic, t in sorted(times.items()):
            if t.size < 2:
                continue
            d = np.diff(t)
            rel = (t[:-1] - self.start_ns) * 1e-9
            for i in np.flatnonzero((d > 1.5 * period_ns) | (d <= 0)):
                if d[i] == 0:
                    issues.append(TimingIssue("duplicate", topic, float(rel[i]), 0.0))
                elif d[i] < 0:
                    issues.append(TimingIssue("out_of_order", topic, float(rel[i]), -d[i] * 1e-9))
                else:
                    issues.append(TimingIssue("gap", topic, float(rel[i]), d[i] * 1e-9))
        return TimingReport(tuple(issues), {k: int(v.size) for k, v in times.items()})

    def check(self) -> RecordingError | None:
        """Read every chunk and decode every signal message; return the first damage.

        Never raises for damage (that is what it reports); ``None`` for a sound file.
        """
        if self.damage is not None:
            return self.damage
        if not self.complete:
            return TruncatedRecordingError(
                f"{self.path}: the file has no footer (truncated, or still being written)"
            )
        sigs = list({s.channel: s for s in self._signals.values()}.values())
        try:
            for _ in self._decoded_chunks(sigs, None, None):
                pass
            if self._salvage and self.damage is not None:
                return self.damage
            self.alarms()
            for a in self._layout.attachments:
                _mcap.read_attachment(self._buf, str(self.path), a)
        except RecordingError as exc:
            return exc
        return self.damage


class _BadMessageError(Exception):
    def __init__(self, error: RecordingError, index: int, t_ns: int) -> None:
        super().__init__(str(error))
        self.error = error
        self.index = index
        self.t_ns = t_ns


def _where(rec: Recording, topic: str, t_ns: int, chunk_offset: int) -> str:
    return (
        f"{rec.path}: message on {topic} at t = {(t_ns - rec.start_ns) * 1e-9:.6g} s "
        f"(log time {t_ns} ns, chunk at byte {chunk_offset})"
    )


def _loads_one(body: bytes, rec: Recording, topic: str, t_ns: int, chunk_offset: int) -> Any:
    try:
        return orjson.loads(body)
    except orjson.JSONDecodeError as exc:
        raise InvalidMessageError(
            f"{_where(rec, topic, t_ns, chunk_offset)} is not valid JSON: {exc}"
        ) from None


def _decode(
    bodies: list[bytes],
    keys: list[_FieldKey],
    times: list[int],
    rec: Recording,
    topic: str,
    chunk_offset: int,
) -> dict[_FieldKey, FloatArray]:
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
                raise _BadMessageError(err, i, times[i]) from None
        raise InvalidMessageError(f"{rec.path}: a message on {topic} is not valid JSON") from None
    out: dict[_FieldKey, FloatArray] = {}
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
            raise _BadMessageError(err, i, times[i]) from None
        out[key] = np.asarray(col, dtype=np.float64)
    return out


def _nested(key: _FieldKey) -> Callable[[Any], Any]:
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


def _align(sigs: list[_Signal], merged: Mapping[int, _ChannelData]) -> tuple[IntArray, FloatArray]:
    """Put the signals on one time axis: shared timestamps, NaN where a topic lacks one."""
    chans = list(dict.fromkeys(s.channel for s in sigs))
    sorted_: dict[int, _ChannelData] = {}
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
