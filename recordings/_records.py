"""The records of the MCAP specification, decoded: one frozen dataclass and decoder each.

Field names are the specification's. Every decoder reads its known fields and ignores
whatever follows them inside the record (the specification lets later minor versions
append fields), so padded records read like plain ones. Chunks are not decoded here:
:func:`iter_records` expands them into the records they hold, as a streaming reader must.

Reference: the MCAP format specification, https://mcap.dev/spec ("Records").
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Final

from . import _mcap
from ._mcap import Buffer, Cursor, ShortError
from .errors import CorruptRecordingError, TruncatedRecordingError


@dataclass(frozen=True)
class Header:
    """Header (0x01)."""

    profile: str
    library: str


@dataclass(frozen=True)
class Footer:
    """Footer (0x02)."""

    summary_start: int
    summary_offset_start: int
    summary_crc: int


@dataclass(frozen=True)
class Schema:
    """Schema (0x03)."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    """Channel (0x04)."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class Message:
    """Message (0x05)."""

    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass(frozen=True)
class ChunkHeader:
    """The fields of a Chunk (0x06) before its records, and where those records lie."""

    message_start_time: int
    message_end_time: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    records_size: int


@dataclass(frozen=True)
class MessageIndex:
    """Message Index (0x07): ``records`` is a list of (log_time, offset)."""

    channel_id: int
    records: list[tuple[int, int]]


@dataclass(frozen=True)
class ChunkIndex:
    """Chunk Index (0x08)."""

    message_start_time: int
    message_end_time: int
    chunk_start_offset: int
    chunk_length: int
    message_index_offsets: dict[int, int]
    message_index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


@dataclass(frozen=True)
class Attachment:
    """Attachment (0x09)."""

    log_time: int
    create_time: int
    name: str
    media_type: str
    data: bytes
    crc: int


@dataclass(frozen=True)
class AttachmentIndex:
    """Attachment Index (0x0A)."""

    offset: int
    length: int
    log_time: int
    create_time: int
    data_size: int
    name: str
    media_type: str


@dataclass(frozen=True)
class Statistics:
    """Statistics (0x0B)."""

    message_count: int
    schema_count: int
    channel_count: int
    attachment_count: int
    metadata_count: int
    chunk_count: int
    message_start_time: int
    message_end_time: int
    channel_message_counts: dict[int, int]


@dataclass(frozen=True)
class Metadata:
    """Metadata (0x0C)."""

    name: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class MetadataIndex:
    """Metadata Index (0x0D)."""

    offset: int
    length: int
    name: str


@dataclass(frozen=True)
class SummaryOffset:
    """Summary Offset (0x0E)."""

    group_opcode: int
    group_start: int
    group_length: int


@dataclass(frozen=True)
class DataEnd:
    """Data End (0x0F)."""

    data_section_crc: int


Record = (
    Header
    | Footer
    | Schema
    | Channel
    | Message
    | ChunkHeader
    | MessageIndex
    | ChunkIndex
    | Attachment
    | AttachmentIndex
    | Statistics
    | Metadata
    | MetadataIndex
    | SummaryOffset
    | DataEnd
)


def _message_index(c: Cursor) -> MessageIndex:
    ch = c.u16()
    size = c.u32()
    sub = Cursor(c.buf, c.take(size), c.pos)
    entries = []
    while sub.pos < sub.end:
        entries.append((sub.u64(), sub.u64()))
    return MessageIndex(ch, entries)


_CHUNK_INDEX_HEAD = struct.Struct("<QQQQI")


def _chunk_index(c: Cursor) -> ChunkIndex:
    """Decode a Chunk Index with a few ``struct`` calls (a summary holds one per chunk)."""
    t0, t1, offset, length, map_size = _CHUNK_INDEX_HEAD.unpack_from(c.buf, c.take(36))
    p = c.take(map_size)
    if map_size % 10:
        raise ShortError
    offsets = dict(struct.iter_unpack("<HQ", c.buf[p : p + map_size]))
    return ChunkIndex(t0, t1, offset, length, offsets, c.u64(), c.string(), c.u64(), c.u64())


def _attachment(c: Cursor) -> Attachment:
    log_t, create_t, name, media = c.u64(), c.u64(), c.string(), c.string()
    data = c.bytes64()
    return Attachment(log_t, create_t, name, media, data, c.u32())


_DECODERS: Final[dict[int, Callable[[Cursor], Record]]] = {
    _mcap.OP_HEADER: lambda c: Header(c.string(), c.string()),
    _mcap.OP_FOOTER: lambda c: Footer(c.u64(), c.u64(), c.u32()),
    _mcap.OP_SCHEMA: lambda c: Schema(c.u16(), c.string(), c.string(), c.bytes32()),
    _mcap.OP_CHANNEL: lambda c: Channel(c.u16(), c.u16(), c.string(), c.string(), c.str_map()),
    _mcap.OP_MESSAGE: lambda c: Message(c.u16(), c.u32(), c.u64(), c.u64(), c.raw(c.end - c.pos)),
    _mcap.OP_CHUNK: lambda c: ChunkHeader(c.u64(), c.u64(), c.u64(), c.u32(), c.string(), c.u64()),
    _mcap.OP_MESSAGE_INDEX: _message_index,
    _mcap.OP_CHUNK_INDEX: _chunk_index,
    _mcap.OP_ATTACHMENT: _attachment,
    _mcap.OP_ATTACHMENT_INDEX: lambda c: AttachmentIndex(
        c.u64(), c.u64(), c.u64(), c.u64(), c.u64(), c.string(), c.string()
    ),
    _mcap.OP_STATISTICS: lambda c: Statistics(
        c.u64(), c.u16(), c.u32(), c.u32(), c.u32(), c.u32(), c.u64(), c.u64(), c.u16_u64_map()
    ),
    _mcap.OP_METADATA: lambda c: Metadata(c.string(), c.str_map()),
    _mcap.OP_METADATA_INDEX: lambda c: MetadataIndex(c.u64(), c.u64(), c.string()),
    _mcap.OP_SUMMARY_OFFSET: lambda c: SummaryOffset(c.u8(), c.u64(), c.u64()),
    _mcap.OP_DATA_END: lambda c: DataEnd(c.u32()),
}


def decode(
    buf: Buffer, op: int, body: int, end: int, path: str, offset: int, chunk: int = -1
) -> Record | None:
    """Decode the record of opcode ``op`` in ``buf[body:end]``; None for an unknown opcode.

    ``offset`` (of the record's opcode) locates it in errors: in the file, or, with
    ``chunk`` (the chunk's offset in the file), in that chunk's records.

    Raises
    ------
    CorruptRecordingError
        When the record is too short for its fields.
    """
    dec = _DECODERS.get(op)
    if dec is None:
        return None
    try:
        return dec(Cursor(buf, body, end))
    except ShortError:
        name = _mcap.opname(op)
        if chunk >= 0:
            raise CorruptRecordingError(
                f"{path}: chunk at byte {chunk}: {name} record at offset {offset} of its "
                "records is too short for its fields"
            ) from None
        raise CorruptRecordingError(
            _mcap.where(path, offset, f"{name} record too short for its fields")
        ) from None


def attachment_at(buf: Buffer, path: str, offset: int) -> Attachment:
    """Return the Attachment record at ``offset``, its CRC checked."""
    end = _mcap.record_end(buf, path, offset, expect=_mcap.OP_ATTACHMENT)
    try:
        att = _attachment(Cursor(buf, offset + 9, end))
    except ShortError:
        raise CorruptRecordingError(
            _mcap.where(path, offset, "attachment record too short for its fields")
        ) from None
    crc_end = offset + 9 + _attachment_len(att) - 4
    if att.crc and zlib.crc32(bytes(buf[offset + 9 : crc_end])) != att.crc:
        raise CorruptRecordingError(
            _mcap.where(path, offset, f"attachment {att.name!r} fails its CRC check")
        )
    return att


def _attachment_len(a: Attachment) -> int:
    """Return the bytes of an attachment record's known fields (padding may follow)."""
    return 8 + 8 + 4 + len(a.name.encode()) + 4 + len(a.media_type.encode()) + 8 + len(a.data) + 4


def iter_records(buf: Buffer, path: str) -> Iterator[Record]:
    """Yield every record of a file in order, each chunk replaced by the records it holds.

    The records of every section (data, summary, summary offsets, footer) come out, as a
    streaming reader sees them; unknown opcodes are skipped.

    Raises
    ------
    NotARecordingError, TruncatedRecordingError, CorruptRecordingError
        Naming the file and the byte offset of the damage.
    """
    _mcap.check_magic(buf, path)
    size = len(buf)
    pos = len(_mcap.MAGIC)
    while True:
        if pos + 9 > size:
            raise TruncatedRecordingError(
                f"{path}: the file ends at byte {size} before its footer (record at byte {pos})"
            )
        op, length = _mcap.HDR.unpack_from(buf, pos)
        nxt = pos + 9 + length
        if nxt > size:
            raise TruncatedRecordingError(
                f"{path}: the file ends at byte {size}, inside a {_mcap.opname(op)} record "
                f"starting at byte {pos} ({length} bytes declared)"
            )
        rec = decode(buf, op, pos + 9, nxt, path, pos)
        if isinstance(rec, ChunkHeader):
            ref = _mcap.ChunkRef(
                pos, rec.message_start_time, rec.message_end_time, rec.compression, 0
            )
            data = _mcap.chunk_data(buf, path, ref)
            for iop, body, end in _mcap.chunk_records(data, path, pos):
                inner = decode(data, iop, body, end, path, body - 9, pos)
                if inner is not None:
                    yield inner
        elif rec is not None:
            yield rec
        pos = nxt
        if isinstance(rec, Footer):
            if bytes(buf[pos:]) != _mcap.MAGIC:
                raise CorruptRecordingError(
                    _mcap.where(path, pos, "the footer is not followed by the closing magic")
                )
            return
