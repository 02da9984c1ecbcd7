"""A small, strict MCAP parser: the records of the MCAP specification, nothing more.

Written here (rather than using ``mcap.reader``) so that every kind of damage becomes one
:class:`~recordings.errors.RecordingError` naming the file and the byte offset, so that a
damaged file can be salvaged up to the damage, and so that the messages of a chunk can
be walked with one ``struct`` call each (the reader then parses many JSON bodies at once).

Reference: the MCAP format specification, https://mcap.dev/spec (records, opcodes, CRCs).
"""

from __future__ import annotations

import mmap
import struct
import zlib
from dataclasses import dataclass, field, replace
from typing import Final

import zstandard

from .errors import (
    CorruptRecordingError,
    NotARecordingError,
    RecordingError,
    TruncatedRecordingError,
    UnsupportedRecordingError,
)

MAGIC: Final = b"\x89MCAP0\r\n"

# The file's bytes: read whole, or memory-mapped so that opening touches only the summary.
Buffer = bytes | bytearray | memoryview | mmap.mmap

OP_HEADER: Final = 0x01
OP_FOOTER: Final = 0x02
OP_SCHEMA: Final = 0x03
OP_CHANNEL: Final = 0x04
OP_MESSAGE: Final = 0x05
OP_CHUNK: Final = 0x06
OP_MESSAGE_INDEX: Final = 0x07
OP_CHUNK_INDEX: Final = 0x08
OP_ATTACHMENT: Final = 0x09
OP_ATTACHMENT_INDEX: Final = 0x0A
OP_STATISTICS: Final = 0x0B
OP_METADATA: Final = 0x0C
OP_METADATA_INDEX: Final = 0x0D
OP_SUMMARY_OFFSET: Final = 0x0E
OP_DATA_END: Final = 0x0F

OPCODE_NAMES: Final = {
    OP_HEADER: "Header",
    OP_FOOTER: "Footer",
    OP_SCHEMA: "Schema",
    OP_CHANNEL: "Channel",
    OP_MESSAGE: "Message",
    OP_CHUNK: "Chunk",
    OP_MESSAGE_INDEX: "MessageIndex",
    OP_CHUNK_INDEX: "ChunkIndex",
    OP_ATTACHMENT: "Attachment",
    OP_ATTACHMENT_INDEX: "AttachmentIndex",
    OP_STATISTICS: "Statistics",
    OP_METADATA: "Metadata",
    OP_METADATA_INDEX: "MetadataIndex",
    OP_SUMMARY_OFFSET: "SummaryOffset",
    OP_DATA_END: "DataEnd",
}

RUN: Final = "\x00records"  # ChunkRef.compression of a run of messages outside chunks
_HDR = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQ")
_MSG_FULL = struct.Struct("<BQHIQ")  # record header and message header together
_FOOTER_LEN: Final = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc
_MAX_DECOMPRESSED: Final = 1 << 32


class _ShortError(Exception):
    """A field runs past the end of its record (internal)."""


class _Cursor:
    """Little-endian field reader over ``buf[pos:end]``; raises _ShortError past ``end``."""

    __slots__ = ("buf", "end", "pos")

    def __init__(self, buf: Buffer, pos: int, end: int) -> None:
        self.buf = buf
        self.pos = pos
        self.end = end

    def _take(self, n: int) -> int:
        p = self.pos
        if p + n > self.end:
            raise _ShortError
        self.pos = p + n
        return p

    def u8(self) -> int:
        return int(self.buf[self._take(1)])

    def u16(self) -> int:
        return int(struct.unpack_from("<H", self.buf, self._take(2))[0])

    def u32(self) -> int:
        return int(struct.unpack_from("<I", self.buf, self._take(4))[0])

    def u64(self) -> int:
        return int(struct.unpack_from("<Q", self.buf, self._take(8))[0])

    def raw(self, n: int) -> bytes:
        p = self._take(n)
        return bytes(self.buf[p : p + n])

    def string(self) -> str:
        try:
            return self.raw(self.u32()).decode("utf-8")
        except UnicodeDecodeError:
            raise _ShortError from None

    def bytes32(self) -> bytes:
        return self.raw(self.u32())

    def bytes64(self) -> bytes:
        return self.raw(self.u64())

    def str_map(self) -> dict[str, str]:
        size = self.u32()
        sub = _Cursor(self.buf, self._take(size), self.pos)
        out: dict[str, str] = {}
        while sub.pos < sub.end:
            k = sub.string()
            out[k] = sub.string()
        return out

    def u16_u64_map(self) -> dict[int, int]:
        size = self.u32()
        sub = _Cursor(self.buf, self._take(size), self.pos)
        out: dict[int, int] = {}
        while sub.pos < sub.end:
            k = sub.u16()
            out[k] = sub.u64()
        return out


@dataclass(frozen=True)
class SchemaRec:
    """A Schema record."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ChannelRec:
    """A Channel record."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class ChunkRef:
    """Where a chunk is (``offset`` of its opcode byte) and what its index says of it."""

    offset: int
    start_ns: int
    end_ns: int
    compression: str
    uncompressed_size: int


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
    """Everything known of a file without reading its messages."""

    schemas: dict[int, SchemaRec] = field(default_factory=dict)
    channels: dict[int, ChannelRec] = field(default_factory=dict)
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


def _where(path: str, offset: int, what: str) -> str:
    return f"{path}: {what} at byte {offset}"


def check_magic(buf: Buffer, path: str) -> None:
    """Raise NotARecordingError unless ``buf`` starts with the MCAP magic."""
    if len(buf) < len(MAGIC) or bytes(buf[: len(MAGIC)]) != MAGIC:
        head = bytes(buf[:8])
        if len(buf) < len(MAGIC) and MAGIC.startswith(head) and head:
            raise TruncatedRecordingError(
                f"{path}: the file ends after {len(buf)} bytes, inside the MCAP magic"
            )
        raise NotARecordingError(f"{path}: not an MCAP file (starts with {head!r})")


def read_attachment(buf: Buffer, path: str, ref: AttachmentRef) -> bytes:
    """Return the data of one attachment, its CRC checked."""
    rec_end = _record_end(buf, path, ref.offset, expect=OP_ATTACHMENT)
    cur = _Cursor(buf, ref.offset + 9, rec_end)
    try:
        cur.u64()
        cur.u64()
        cur.string()
        cur.string()
        data = cur.bytes64()
        crc_end = cur.pos
        crc = cur.u32()
    except _ShortError:
        raise CorruptRecordingError(
            _where(path, ref.offset, "attachment record too short for its fields")
        ) from None
    if crc and zlib.crc32(bytes(buf[ref.offset + 9 : crc_end])) != crc:
        raise CorruptRecordingError(
            _where(path, ref.offset, f"attachment {ref.name!r} fails its CRC check")
        )
    return data


def _record_end(buf: Buffer, path: str, offset: int, *, expect: int) -> int:
    if offset + 9 > len(buf):
        raise CorruptRecordingError(_where(path, offset, "an index points past the end of file"))
    op, length = _HDR.unpack_from(buf, offset)
    if op != expect:
        raise CorruptRecordingError(
            _where(
                path,
                offset,
                f"expected a {OPCODE_NAMES[expect]} record, found opcode 0x{op:02x}",
            )
        )
    end = offset + 9 + length
    if end > len(buf):
        raise CorruptRecordingError(_where(path, offset, "a record runs past the end of file"))
    return int(end)


def chunk_data(buf: Buffer, path: str, ref: ChunkRef) -> bytes:
    """Return the decompressed records of one chunk, with its CRC checked.

    Raises
    ------
    CorruptRecordingError
        On a bad CRC, bad compression data or impossible sizes, naming the chunk's offset.
    """
    if ref.compression == RUN:
        return bytes(buf[ref.offset : ref.offset + ref.uncompressed_size])
    rec_end = _record_end(buf, path, ref.offset, expect=OP_CHUNK)
    cur = _Cursor(buf, ref.offset + 9, rec_end)
    try:
        cur.u64()
        cur.u64()
        size = cur.u64()
        crc = cur.u32()
        compression = cur.string()
        n = cur.u64()
        p = cur._take(n)
    except _ShortError:
        raise CorruptRecordingError(
            _where(path, ref.offset, "chunk record too short for its fields")
        ) from None
    where = f"chunk at byte {ref.offset}"
    payload = buf[p : p + n]
    if compression == "zstd":
        if size > _MAX_DECOMPRESSED:
            raise CorruptRecordingError(f"{path}: {where} declares {size} bytes uncompressed")
        try:
            data = zstandard.ZstdDecompressor().decompress(payload, max_output_size=size)
        except zstandard.ZstdError as exc:
            raise CorruptRecordingError(
                f"{path}: {where} has bad zstd compression data ({exc})"
            ) from None
    elif compression == "":
        data = bytes(payload)
    else:
        raise UnsupportedRecordingError(
            f"{path}: {where} uses compression {compression!r}; only zstd and none are read"
        )
    if len(data) != size:
        raise CorruptRecordingError(
            f"{path}: {where} decompresses to {len(data)} bytes, its header says {size}"
        )
    if crc and zlib.crc32(data) != crc:
        raise CorruptRecordingError(
            f"{path}: {where} fails its CRC check (data damaged; header CRC {crc:#010x}, "
            f"computed {zlib.crc32(data):#010x})"
        )
    return data


def _schema(cur: _Cursor) -> SchemaRec:
    return SchemaRec(id=cur.u16(), name=cur.string(), encoding=cur.string(), data=cur.bytes32())


def _channel(cur: _Cursor) -> ChannelRec:
    return ChannelRec(
        id=cur.u16(),
        schema_id=cur.u16(),
        topic=cur.string(),
        message_encoding=cur.string(),
        metadata=cur.str_map(),
    )


def walk_chunk(
    data: bytes,
    path: str,
    chunk_offset: int,
    wanted: dict[int, tuple[list[int], list[bytes]]] | None,
    layout: Layout | None = None,
) -> int:
    """Walk the records of a decompressed chunk and return how many messages it holds.

    Messages of the channels in ``wanted`` are appended to ``wanted[id] = (times, bodies)``;
    schema and channel records are added to ``layout`` when given.
    """
    if wanted is not None and layout is None:
        pos, count = _walk_messages(data, wanted)
        if pos == len(data):
            return count
        # a short tail or a damaged record: the careful walk finds and names it
        return count + _walk_careful(data, path, chunk_offset, wanted, None, pos)
    return _walk_careful(data, path, chunk_offset, wanted, layout, 0)


def _walk_messages(
    data: bytes, wanted: dict[int, tuple[list[int], list[bytes]]]
) -> tuple[int, int]:
    """Fast path: opcode, length and the message header in one unpack per record.

    Returns where it stopped and how many messages it passed; stops (without judging) at
    the first record it cannot take whole, for the careful walk to examine.
    """
    n = len(data)
    pos = 0
    count = 0
    full = _MSG_FULL.unpack_from
    get = wanted.get
    try:
        while pos < n:
            op, length, ch, _, t = full(data, pos)
            nxt = pos + 9 + length
            if nxt > n:
                break
            if op == 0x05:
                if length < 22:
                    break
                count += 1
                slot = get(ch)
                if slot is not None:
                    slot[0].append(t)
                    slot[1].append(data[pos + 31 : nxt])
            pos = nxt
    except struct.error:
        pass  # fewer than 23 bytes left: the careful walk takes the tail
    return pos, count


def _walk_careful(
    data: bytes,
    path: str,
    chunk_offset: int,
    wanted: dict[int, tuple[list[int], list[bytes]]] | None,
    layout: Layout | None,
    pos: int,
) -> int:
    n = len(data)
    count = 0
    hdr = _HDR.unpack_from
    msg = _MSG.unpack_from
    while pos < n:
        if pos + 9 > n:
            raise CorruptRecordingError(
                f"{path}: chunk at byte {chunk_offset} ends inside a record header"
                f" (offset {pos} of its records)"
            )
        op, length = hdr(data, pos)
        body = pos + 9
        nxt = body + length
        if nxt > n:
            raise CorruptRecordingError(
                f"{path}: chunk at byte {chunk_offset}: a {OPCODE_NAMES.get(op, hex(op))} "
                f"record at offset {pos} of its records runs past the chunk's end"
            )
        if op == OP_MESSAGE:
            if length < 22:
                raise CorruptRecordingError(
                    f"{path}: chunk at byte {chunk_offset}: message record at offset {pos} "
                    f"is {length} bytes, shorter than its header"
                )
            count += 1
            if wanted is not None:
                ch, _, t = msg(data, body)
                slot = wanted.get(ch)
                if slot is not None:
                    slot[0].append(t)
                    slot[1].append(data[body + 22 : nxt])
        elif layout is not None and op in (OP_SCHEMA, OP_CHANNEL):
            cur = _Cursor(data, body, nxt)
            try:
                if op == OP_SCHEMA:
                    s = _schema(cur)
                    layout.schemas[s.id] = s
                else:
                    c = _channel(cur)
                    layout.channels[c.id] = c
            except _ShortError:
                raise CorruptRecordingError(
                    f"{path}: chunk at byte {chunk_offset}: {OPCODE_NAMES[op]} record at "
                    f"offset {pos} of its records is too short for its fields"
                ) from None
        pos = nxt
    return count


def read_layout(buf: Buffer, path: str, *, salvage: bool) -> Layout:
    """Return the layout of a whole file, from its summary section when that is sound.

    Without a footer (a truncated file, or one still being written) the data section is
    scanned record by record; the chunks are decompressed to find their channels.
    Damage raises, or with ``salvage`` is kept in ``Layout.damage`` and everything
    complete before it is returned.
    """
    check_magic(buf, path)
    layout = _from_summary(buf, path, salvage=salvage)
    if layout is not None:
        return layout
    layout = Layout()
    scan(buf, path, layout, salvage=salvage)
    return layout


def _has_footer(buf: Buffer) -> bool:
    size = len(buf)
    if size < len(MAGIC) * 2 + _FOOTER_LEN or bytes(buf[-len(MAGIC) :]) != MAGIC:
        return False
    op, length = _HDR.unpack_from(buf, size - len(MAGIC) - _FOOTER_LEN)
    return bool(op == OP_FOOTER and length == 20)


def _from_summary(buf: Buffer, path: str, *, salvage: bool) -> Layout | None:
    size = len(buf)
    if size < len(MAGIC) * 2 + _FOOTER_LEN or bytes(buf[-len(MAGIC) :]) != MAGIC:
        return None
    foot = size - len(MAGIC) - _FOOTER_LEN
    op, length = _HDR.unpack_from(buf, foot)
    if op != OP_FOOTER or length != 20:
        return None
    summary_start, summary_offset_start, summary_crc = struct.unpack_from("<QQI", buf, foot + 9)
    if summary_start == 0:
        return None  # no summary: scan
    try:
        if not len(MAGIC) <= summary_start <= foot:
            raise CorruptRecordingError(
                _where(path, foot, f"footer points to a summary at byte {summary_start}")
            )
        if summary_crc and zlib.crc32(bytes(buf[summary_start : foot + 9 + 16])) != summary_crc:
            raise CorruptRecordingError(
                _where(path, summary_start, "summary section fails its CRC check")
            )
        layout = Layout(complete=True)
        end = foot if summary_offset_start == 0 else summary_offset_start
        _summary_records(buf, path, layout, summary_start, end)
        if layout.message_count and not layout.chunks:
            return None  # an unchunked file: its messages are found by scanning
        return layout
    except CorruptRecordingError as exc:
        if not salvage:
            raise
        layout = Layout()
        scan(buf, path, layout, salvage=True)
        if layout.damage is None:
            layout.damage = exc
        return layout


def _summary_records(buf: Buffer, path: str, layout: Layout, start: int, end: int) -> None:
    pos = start
    meta_offsets: list[int] = []
    while pos < end:
        if pos + 9 > end:
            raise CorruptRecordingError(_where(path, pos, "summary ends inside a record header"))
        op, length = _HDR.unpack_from(buf, pos)
        body = pos + 9
        nxt = body + length
        if nxt > end:
            raise CorruptRecordingError(
                _where(path, pos, f"summary {OPCODE_NAMES.get(op, hex(op))} record overruns")
            )
        cur = _Cursor(buf, body, nxt)
        try:
            if op == OP_SCHEMA:
                s = _schema(cur)
                layout.schemas[s.id] = s
            elif op == OP_CHANNEL:
                c = _channel(cur)
                layout.channels[c.id] = c
            elif op == OP_STATISTICS:
                layout.message_count = cur.u64()
                cur.u16()
                cur.u32()
                cur.u32()
                cur.u32()
                cur.u32()
                t0, t1 = cur.u64(), cur.u64()
                if layout.message_count:
                    layout.start_ns, layout.end_ns = t0, t1
            elif op == OP_CHUNK_INDEX:
                t0, t1 = cur.u64(), cur.u64()
                offset = cur.u64()
                cur.u64()
                cur.u16_u64_map()
                cur.u64()
                compression = cur.string()
                cur.u64()
                usize = cur.u64()
                layout.chunks.append(ChunkRef(offset, t0, t1, compression, usize))
            elif op == OP_ATTACHMENT_INDEX:
                offset = cur.u64()
                cur.u64()
                log_t, create_t, dsize = cur.u64(), cur.u64(), cur.u64()
                name, media = cur.string(), cur.string()
                layout.attachments.append(
                    AttachmentRef(offset, name, media, log_t, create_t, dsize)
                )
            elif op == OP_METADATA_INDEX:
                meta_offsets.append(cur.u64())
        except _ShortError:
            raise CorruptRecordingError(
                _where(path, pos, f"summary {OPCODE_NAMES.get(op, hex(op))} record too short")
            ) from None
        pos = nxt
    for offset in meta_offsets:
        rec_end = _record_end(buf, path, offset, expect=OP_METADATA)
        cur = _Cursor(buf, offset + 9, rec_end)
        try:
            layout.metadata.append((cur.string(), cur.str_map()))
        except _ShortError:
            raise CorruptRecordingError(_where(path, offset, "metadata record too short")) from None
    for ref in layout.chunks:
        _record_end(buf, path, ref.offset, expect=OP_CHUNK)
    layout.chunks.sort(key=lambda r: r.offset)


def scan(buf: Buffer, path: str, layout: Layout, *, salvage: bool) -> None:
    """Scan the data section from ``layout.scan_offset``, adding to ``layout``.

    Stops at the footer (``layout.complete``), at the end of the data written so far, or
    at damage. ``layout.scan_offset`` is left after the last complete record, where a
    follower continues once the file has grown.
    """
    size = len(buf)
    pos = layout.scan_offset
    try:
        while True:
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
            op, length = _HDR.unpack_from(buf, pos)
            body = pos + 9
            nxt = body + length
            name = OPCODE_NAMES.get(op, f"unknown (opcode 0x{op:02x})")
            if nxt > size:
                if length > 1 << 40:
                    raise CorruptRecordingError(
                        _where(path, pos, f"{name} record declares an impossible length {length}")
                    )
                raise TruncatedRecordingError(
                    f"{path}: the file ends at byte {size}, inside a {name} record starting at "
                    f"byte {pos} ({length} bytes declared)"
                )
            cur = _Cursor(buf, body, nxt)
            try:
                if op == OP_HEADER:
                    cur.string()
                    layout.library = cur.string()
                elif op == OP_SCHEMA:
                    s = _schema(cur)
                    layout.schemas[s.id] = s
                elif op == OP_CHANNEL:
                    c = _channel(cur)
                    layout.channels[c.id] = c
                elif op == OP_CHUNK:
                    t0, t1 = cur.u64(), cur.u64()
                    usize = cur.u64()
                    cur.u32()
                    compression = cur.string()
                    ref = ChunkRef(pos, t0, t1, compression, usize)
                    count = walk_chunk(chunk_data(buf, path, ref), path, pos, None, layout)
                    if count:
                        layout.chunks.append(ref)
                        layout.message_count = (layout.message_count or 0) + count
                        t_lo, t_hi = layout.start_ns, layout.end_ns
                        layout.start_ns = t0 if t_lo is None else min(t0, t_lo)
                        layout.end_ns = t1 if t_hi is None else max(t1, t_hi)
                elif op == OP_METADATA:
                    layout.metadata.append((cur.string(), cur.str_map()))
                elif op == OP_ATTACHMENT:
                    log_t, create_t = cur.u64(), cur.u64()
                    aname, media = cur.string(), cur.string()
                    dsize = cur.u64()
                    layout.attachments.append(
                        AttachmentRef(pos, aname, media, log_t, create_t, dsize)
                    )
                elif op == OP_MESSAGE:
                    # An unchunked file: consecutive messages form a run read like a chunk.
                    cur.u16()
                    cur.u32()
                    t = cur.u64()
                    cur.u64()
                    last = layout.chunks[-1] if layout.chunks else None
                    if (
                        last is not None
                        and last.compression == RUN
                        and (last.offset + last.uncompressed_size == pos)
                    ):
                        layout.chunks[-1] = replace(
                            last,
                            start_ns=min(last.start_ns, t),
                            end_ns=max(last.end_ns, t),
                            uncompressed_size=nxt - last.offset,
                        )
                    else:
                        layout.chunks.append(ChunkRef(pos, t, t, RUN, nxt - pos))
                    layout.message_count = (layout.message_count or 0) + 1
                    t_lo, t_hi = layout.start_ns, layout.end_ns
                    layout.start_ns = t if t_lo is None else min(t, t_lo)
                    layout.end_ns = t if t_hi is None else max(t, t_hi)
                elif op in (OP_DATA_END, OP_FOOTER):
                    layout.scan_offset = nxt
                    if op == OP_DATA_END and not _has_footer(buf):
                        raise TruncatedRecordingError(
                            f"{path}: the file ends at byte {size}, after its data section but "
                            "without its footer (the summary is lost; the data are complete)"
                        )
                    # The summary follows DataEnd; what it says has just been scanned.
                    layout.complete = True
                    return
            except _ShortError:
                raise CorruptRecordingError(
                    _where(path, pos, f"{name} record too short for its fields")
                ) from None
            pos = nxt
            layout.scan_offset = pos
    except RecordingError as exc:
        if not salvage:
            raise
        layout.damage = exc
