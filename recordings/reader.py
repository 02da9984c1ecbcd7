"""Read recordings: the MCAP layout of the contract, or any JSON MCAP through a mapping.

The summary section gives the suspensions, signals, sample rate, start and duration
without reading a message; what a summary lacks is found in the data section
(:mod:`recordings._layout`). Reading walks the chunks in place (one ``struct`` unpack per
record) and parses the bodies with ``orjson`` in one C-level ``map`` per channel and
chunk (:mod:`recordings._decode`).
"""

from __future__ import annotations

import mmap
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from observer import FloatArray, IntArray

from . import _audit, _decode, _follow, _layout, _mcap, _reader_attachments, _signals
from ._decode import Signal
from ._files import map_file
from ._source import ChunkSource
from ._timing import TimingIssue, TimingReport, timing_report
from ._types import Attachment, ChannelInfo, channel_infos
from .errors import RecordingError, TimingWarning, UnknownSignalError
from .schema import ALARM_TOPIC, SESSION_METADATA

__all__ = [
    "Attachment",
    "ChannelInfo",
    "Recording",
    "TimingIssue",
    "TimingReport",
    "open_recording",
]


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
    buf = map_file(p)
    layout = _layout.read_layout(buf, str(p), salvage=salvage)
    return Recording(p, buf, layout, mapping=mapping, salvage=salvage)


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
    channels : tuple of ChannelInfo
        Every channel with its schema (a property), from the summary or the data section.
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
        layout: _layout.Layout,
        *,
        mapping: Mapping[str, str] | None,
        salvage: bool,
    ) -> None:
        self.path = path
        self._buf = buf
        self._layout = layout
        self._mapping = dict(mapping or {})
        self.complete = layout.complete
        self.metadata_records = tuple(layout.metadata)
        session: dict[str, str] = {}
        for name, data in layout.metadata:
            if name == SESSION_METADATA:
                session.update(data)
        self.metadata = session
        self.attachments = _reader_attachments.public_attachments(layout)
        self.message_count = int(layout.message_count or 0)
        self.start_ns = int(layout.start_ns or 0)
        self.end_ns = int(layout.end_ns if layout.end_ns is not None else self.start_ns)
        self._src = ChunkSource(buf, str(path), layout, salvage=salvage, start_ns=self.start_ns)
        self.suspensions, self._signals, self.signals = _signals.resolve(
            str(path), layout.channels, session, self._mapping
        )
        first = next(iter(self._signals.values()), None)
        self.sample_rate_hz = _signals.sample_rate(
            session, lambda: self._src.first_times(first.channel) if first else []
        )
        period = 1.0 / self.sample_rate_hz if self.sample_rate_hz > 0 else 0.0
        self.duration_s = (self.end_ns - self.start_ns) * 1e-9 + (
            period if self.message_count else 0.0
        )

    @property
    def damage(self) -> RecordingError | None:
        """With ``salvage``, the damage found so far (reading stops before it)."""
        return self._src.damage

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Release the file's memory map (reading afterwards raises RecordingError)."""
        if isinstance(self._buf, mmap.mmap):
            self._buf.close()
        self._buf = b""
        self._src.buf = b""
        self._src.closed = True

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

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

    @property
    def channels(self) -> tuple[ChannelInfo, ...]:
        """Every channel of the file with its schema, by channel id."""
        return channel_infos(self._layout.channels, self._layout.schemas)

    def signal_topic(self, signal: str) -> str:
        """Return the ``topic.field`` path a signal is read from."""
        s = self._lookup([signal])[0]
        return s.topic + "." + ".".join(s.path)

    def _lookup(self, signals: str | Sequence[str]) -> list[Signal]:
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
        if self._src.closed:
            raise RecordingError(f"{self.path}: the recording is closed")
        return _reader_attachments.attachment_data(self._buf, str(self.path), self._layout, name)

    def model_document(self) -> dict[str, Any] | None:
        """Return the attached observer model document (the last JSON one), or None."""
        return _reader_attachments.model_document(str(self.path), self.attachments, self.attachment)

    def alarms(self) -> list[dict[str, Any]]:
        """Return the alarm transitions logged on ``/modescope/alarms``, in time order.

        Each is the logged ``alarm`` object plus ``t_ns`` (its log time).
        """
        chans = {c.id for c in self._layout.channels.values() if c.topic == ALARM_TOPIC}
        return self._src.alarms(chans, ALARM_TOPIC)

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
        parts: dict[int, list[_decode.ChannelData]] = {s.channel: [] for s in sigs}
        for chunk in self._src.decoded(sigs, t_lo, t_hi):
            for ch, cd in chunk.items():
                parts[ch].append(cd)
        merged = {ch: _decode.merge(sigs, ch, lst) for ch, lst in parts.items()}
        if on_timing == "warn":
            times = {s.topic: merged[s.channel][0] for s in sigs}
            report = timing_report(times, self.start_ns, self.sample_rate_hz)
            if not report.ok:
                warnings.warn(f"{self.path}: {report}", TimingWarning, stacklevel=2)
        t_ns, data = _decode.align(sigs, merged)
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
        chunks = self._src.decoded(sigs, t_lo, t_hi)
        return _decode.stream_blocks(sigs, int(block_len), chunks, self._rel)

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
        return _follow.follow(
            self.path, self._mapping, names, block_len, poll_s, idle_timeout_s, sleep, from_start
        )

    # ------------------------------------------------------------------ timing, checks
    def timing_report(self, signals: str | Sequence[str] | None = None) -> TimingReport:
        """Find gaps, duplicate and out-of-order timestamps (all signal channels by default).

        Reads only the message times, in file order, so out-of-order ones are seen.
        """
        sigs = self._lookup(signals) if signals is not None else list(self._signals.values())
        channels = {s.channel: s.topic for s in sigs}
        times: dict[int, list[int]] = {c: [] for c in channels}
        for _, slots in self._src.walk(set(channels), None, None):
            for ch in channels:
                times[ch].extend(slots[ch][0])
        arrays = {channels[c]: np.asarray(t, dtype=np.int64) for c, t in times.items()}
        return timing_report(arrays, self.start_ns, self.sample_rate_hz)

    def check(self) -> RecordingError | None:
        """Read every record, decode every signal message; return the first damage.

        The summary's counts (messages per channel, chunks, schemas, channels,
        attachments, metadata), time span and indexes are compared with what the data
        section holds; every chunk's and attachment's CRC is checked. Never raises for
        damage (that is what it reports); ``None`` for a sound file.
        """
        sigs = list({s.channel: s for s in self._signals.values()}.values())
        alarm_channels = {c.id for c in self._layout.channels.values() if c.topic == ALARM_TOPIC}
        return _audit.check(self._src, sigs, alarm_channels, ALARM_TOPIC)
