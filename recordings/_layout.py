"""What an MCAP file holds without reading its messages: from its summary, else its data.

Every group of the summary section is optional (MCAP specification, "Summary Section"):
a file may lack Statistics, Chunk Indexes, the repeated Schemas and Channels, the
Attachment and Metadata Indexes, or the whole summary. What the summary holds is taken
from it; what it lacks is found by scanning the data section (decompressing the chunks
only when the channels or the message counts are needed from them: without Statistics,
counts come from the Message Indexes the Chunk Indexes point to). (The summary
itself is read in :mod:`recordings._summary`; :mod:`recordings._audit` compares it with
what the data section holds.)

Reference: the MCAP format specification, https://mcap.dev/spec ("Summary Section",
"Statistics", "Chunk Index") and its implementation notes, https://mcap.dev/spec/notes.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field, replace

from . import _mcap
from . import _records as rec
from ._mcap import MAGIC, Buffer, ChunkRef
from ._summary import Known, Summary, footer, read_summary
from .errors import CorruptRecordingError, RecordingError, TruncatedRecordingError

_MSG_INDEX = struct.Struct("<HI")  # Message Index: channel id, byte length of its records


@dataclass(frozen=True)
class AttachmentRef:
    """An attachment's place and description (the data are read on demand)."""

    offset: int
    name: str
    media_type: str
    log_time_ns: int
    create_time_ns: int
    size: int


@dataclass
class Layout:
    """Everything known of a file without reading its messages.

    ``channel_counts`` and ``chunk_offsets`` are filled by a scan that opens the chunks
    (what the data section holds, for :func:`audit`); ``summary`` is the summary read,
    if the file has one.
    """

    schemas: dict[int, rec.Schema] = field(default_factory=dict)
    channels: dict[int, rec.Channel] = field(default_factory=dict)
    chunks: list[ChunkRef] = field(default_factory=list)
    attachments: list[AttachmentRef] = field(default_factory=list)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    message_count: int | None = None
    start_ns: int | None = None
    end_ns: int | None = None
    complete: bool = False
    library: str = ""
    damage: RecordingError | None = None
    scan_offset: int = len(MAGIC)
    channel_counts: dict[int, int] = field(default_factory=dict)
    chunk_offsets: list[int] = field(default_factory=list)
    summary: Summary | None = None

    def add_times(self, count: int, lo: int, hi: int) -> None:
        """Count ``count`` more messages whose log times span ``[lo, hi]``."""
        self.message_count = (self.message_count or 0) + count
        self.start_ns = lo if self.start_ns is None else min(lo, self.start_ns)
        self.end_ns = hi if self.end_ns is None else max(hi, self.end_ns)


def read_layout(buf: Buffer, path: str, *, salvage: bool) -> Layout:
    """Return the layout of a whole file: its summary, completed from its data section.

    Without a footer (a truncated file, or one still being written) or without a summary,
    the data section is scanned record by record. Damage raises, or with ``salvage`` is
    kept in ``Layout.damage`` and everything complete before it is returned.
    """
    _mcap.check_magic(buf, path)
    try:
        summary, stop = read_summary(buf, path)
        if summary is not None:
            return _from_summary(buf, path, summary, stop, salvage=salvage)
    except CorruptRecordingError as exc:
        if not salvage:
            raise
        layout = Layout()
        scan(buf, path, layout, salvage=True)
        layout.damage = layout.damage or exc
        return layout
    layout = Layout()
    scan(buf, path, layout, salvage=salvage)
    return layout


def _from_summary(buf: Buffer, path: str, summary: Summary, stop: int, *, salvage: bool) -> Layout:
    """Take what the summary holds; scan the data section for the groups it lacks."""
    st = summary.statistics
    layout = Layout(complete=True, summary=summary)
    layout.schemas.update(summary.schemas)
    layout.channels.update(summary.channels)
    for ci in summary.chunk_indexes:
        _mcap.record_end(buf, path, ci.chunk_start_offset, expect=_mcap.OP_CHUNK)
        layout.chunks.append(
            ChunkRef(
                ci.chunk_start_offset,
                ci.message_start_time,
                ci.message_end_time,
                ci.compression,
                ci.uncompressed_size,
            )
        )
    layout.chunks.sort(key=lambda r: r.offset)
    for ai in summary.attachment_indexes:
        layout.attachments.append(
            AttachmentRef(
                ai.offset, ai.name, ai.media_type, ai.log_time, ai.create_time, ai.data_size
            )
        )
    for mi in summary.metadata_indexes:
        end = _mcap.record_end(buf, path, mi.offset, expect=_mcap.OP_METADATA)
        md = rec.decode(buf, _mcap.OP_METADATA, mi.offset + 9, end, path, mi.offset)
        if isinstance(md, rec.Metadata):
            layout.metadata.append((md.name, md.metadata))
    if st is not None:
        layout.message_count = st.message_count
        if st.message_count:
            layout.start_ns, layout.end_ns = st.message_start_time, st.message_end_time
    known = Known.of(summary)
    if known.everything:
        return layout
    indexed = None if known.counts or not known.chunks else _indexed_counts(buf, path, summary)
    data = Layout(complete=True)
    open_chunks = not (known.channels and (known.counts or indexed is not None))
    scan(buf, path, data, salvage=salvage, open_chunks=open_chunks, stop=stop)
    layout.damage = data.damage
    if not known.chunks:
        layout.chunks = data.chunks
    if not known.channels:
        layout.schemas.update(data.schemas)
        layout.channels.update(data.channels)
    if not known.attachments:
        layout.attachments = data.attachments
    if not known.metadata:
        layout.metadata = data.metadata
    if not known.counts and indexed is not None:
        layout.channel_counts = indexed.channel_counts
        layout.message_count = indexed.message_count or 0
        layout.start_ns, layout.end_ns = indexed.start_ns, indexed.end_ns
    elif not known.counts:
        layout.message_count = data.message_count or 0
        layout.start_ns, layout.end_ns = data.start_ns, data.end_ns
        layout.channel_counts = data.channel_counts
    layout.library = data.library
    return layout


def _indexed_counts(buf: Buffer, path: str, summary: Summary) -> Layout | None:
    """Message counts and times from the Chunk and Message Indexes, no chunk opened.

    Without Statistics, each chunk's Message Indexes (one per channel, after the chunk,
    uncompressed: 16 bytes per message) give its counts, and its Chunk Index the log-time
    span of its messages. ``None`` when a chunk with messages has no Message Index (its
    counts are in its compressed records only).
    """
    out = Layout()
    for ci in summary.chunk_indexes:
        if not ci.message_index_offsets:
            if ci.uncompressed_size == 0:
                continue  # an empty chunk
            return None
        n = 0
        for ch, offset in ci.message_index_offsets.items():
            end = _mcap.record_end(buf, path, offset, expect=_mcap.OP_MESSAGE_INDEX)
            if end - offset - 9 < 6:
                raise CorruptRecordingError(
                    _mcap.where(path, offset, "Message Index record too short for its fields")
                )
            got, size = _MSG_INDEX.unpack_from(buf, offset + 9)
            if got != ch or size % 16 or offset + 15 + size > end:
                raise CorruptRecordingError(
                    _mcap.where(
                        path,
                        offset,
                        f"Message Index of channel {got} ({size} bytes of records) where the "
                        f"Chunk Index of the chunk at byte {ci.chunk_start_offset} names "
                        f"channel {ch}",
                    )
                )
            out.channel_counts[ch] = out.channel_counts.get(ch, 0) + size // 16
            n += size // 16
        if n:
            out.add_times(n, ci.message_start_time, ci.message_end_time)
    return out


def scan(
    buf: Buffer,
    path: str,
    layout: Layout,
    *,
    salvage: bool,
    open_chunks: bool = True,
    stop: int = 0,
) -> None:
    """Scan the data section from ``layout.scan_offset``, adding to ``layout``.

    Stops at DataEnd or the footer (``layout.complete``), at ``stop`` (the summary's
    start) when given, at the end of the data written so far, or at damage.
    ``layout.scan_offset`` is left after the last complete record, where a follower
    continues once the file has grown. With ``open_chunks`` every chunk is decompressed
    and walked for its schemas, channels, message counts and times; without, chunks are
    listed from their headers.
    """
    size = len(buf)
    pos = layout.scan_offset
    try:
        while True:
            if pos == stop and stop:
                layout.complete = True
                return
            if pos == size:
                raise TruncatedRecordingError(
                    f"{path}: the file ends at byte {size} without a footer "
                    "(truncated, or still being written)"
                )
            if pos + 9 > size:
                raise TruncatedRecordingError(
                    f"{path}: the file ends at byte {size}, inside the header of a record "
                    f"starting at byte {pos}"
                )
            op, length = _mcap.HDR.unpack_from(buf, pos)
            nxt = pos + 9 + length
            if nxt > size:
                name = _mcap.opname(op)
                if length > 1 << 40:
                    raise CorruptRecordingError(
                        _mcap.where(
                            path, pos, f"{name} record declares an impossible length {length}"
                        )
                    )
                raise TruncatedRecordingError(
                    f"{path}: the file ends at byte {size}, inside a {name} record starting at "
                    f"byte {pos} ({length} bytes declared)"
                )
            if op == _mcap.OP_MESSAGE:
                _message(buf, path, layout, pos, nxt)
            elif _record(buf, path, layout, op, pos, nxt, open_chunks=open_chunks):
                return
            pos = nxt
            layout.scan_offset = pos
    except RecordingError as exc:
        if not salvage:
            raise
        layout.damage = exc


def _message(buf: Buffer, path: str, layout: Layout, pos: int, nxt: int) -> None:
    """Take an unchunked message: consecutive ones form a run, read like a chunk."""
    if nxt - pos - 9 < 22:
        raise CorruptRecordingError(
            _mcap.where(path, pos, "Message record too short for its fields")
        )
    ch, _, t = _mcap.MSG.unpack_from(buf, pos + 9)
    last = layout.chunks[-1] if layout.chunks else None
    if (
        last is not None
        and last.compression == _mcap.RUN
        and last.offset + last.uncompressed_size == pos
    ):
        layout.chunks[-1] = replace(
            last,
            start_ns=min(last.start_ns, t),
            end_ns=max(last.end_ns, t),
            uncompressed_size=nxt - last.offset,
        )
    else:
        layout.chunks.append(ChunkRef(pos, t, t, _mcap.RUN, nxt - pos))
    layout.channel_counts[ch] = layout.channel_counts.get(ch, 0) + 1
    layout.add_times(1, t, t)


_SCANNED = frozenset(
    (
        _mcap.OP_HEADER,
        _mcap.OP_SCHEMA,
        _mcap.OP_CHANNEL,
        _mcap.OP_CHUNK,
        _mcap.OP_METADATA,
        _mcap.OP_ATTACHMENT,
        _mcap.OP_DATA_END,
        _mcap.OP_FOOTER,
    )
)


def _record(
    buf: Buffer, path: str, layout: Layout, op: int, pos: int, nxt: int, *, open_chunks: bool
) -> bool:
    """Take one record of the data section into ``layout``; True at its end."""
    if op not in _SCANNED:
        return False  # message indexes, and opcodes a later version may add
    r = rec.decode(buf, op, pos + 9, nxt, path, pos)
    if isinstance(r, rec.Header):
        layout.library = r.library
    elif isinstance(r, rec.Schema):
        layout.schemas[r.id] = r
    elif isinstance(r, rec.Channel):
        layout.channels[r.id] = r
    elif isinstance(r, rec.ChunkHeader):
        ref = ChunkRef(
            pos, r.message_start_time, r.message_end_time, r.compression, r.uncompressed_size
        )
        layout.chunk_offsets.append(pos)
        if not open_chunks or _open_chunk(buf, path, layout, ref):
            layout.chunks.append(ref)
    elif isinstance(r, rec.Metadata):
        layout.metadata.append((r.name, r.metadata))
    elif isinstance(r, rec.Attachment):
        layout.attachments.append(
            AttachmentRef(pos, r.name, r.media_type, r.log_time, r.create_time, len(r.data))
        )
    elif isinstance(r, rec.DataEnd | rec.Footer):
        layout.scan_offset = nxt
        if isinstance(r, rec.DataEnd) and footer(buf) is None:
            raise TruncatedRecordingError(
                f"{path}: the file ends at byte {len(buf)}, after its data section but "
                "without its footer (the summary is lost; the data are complete)"
            )
        # The summary follows DataEnd; what it says has just been scanned.
        layout.complete = True
        return True
    return False


def _open_chunk(buf: Buffer, path: str, layout: Layout, ref: ChunkRef) -> bool:
    """Walk a chunk for schemas, channels, counts and times; True if it holds messages."""
    data = _mcap.chunk_data(buf, path, ref)
    counts: dict[int, int] = {}
    lo = hi = None
    schemas: list[rec.Schema] = []
    channels: list[rec.Channel] = []
    unpack = _mcap.MSG.unpack_from
    for op, body, end in _mcap.chunk_records(data, path, ref.offset):
        if op == _mcap.OP_MESSAGE:
            ch, _, t = unpack(data, body)
            counts[ch] = counts.get(ch, 0) + 1
            lo = t if lo is None or t < lo else lo
            hi = t if hi is None or t > hi else hi
        elif op in (_mcap.OP_SCHEMA, _mcap.OP_CHANNEL):
            r = rec.decode(data, op, body, end, path, body - 9, ref.offset)
            if isinstance(r, rec.Schema):
                schemas.append(r)
            elif isinstance(r, rec.Channel):
                channels.append(r)
    layout.schemas.update((s.id, s) for s in schemas)
    layout.channels.update((c.id, c) for c in channels)
    for ch, n in counts.items():
        layout.channel_counts[ch] = layout.channel_counts.get(ch, 0) + n
    if lo is None or hi is None:
        return False
    layout.add_times(sum(counts.values()), lo, hi)
    return True
