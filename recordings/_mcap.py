"""A small, strict MCAP parser: byte-level reading, chunk decompression, the message walk.

Written here (rather than using ``mcap.reader``) so that every kind of damage becomes one
:class:`~recordings.errors.RecordingError` naming the file and the byte offset, so that a
damaged file can be salvaged up to the damage, and so that the messages of a chunk can
be walked with one ``struct`` call each (the reader then parses many JSON bodies at once).
The records themselves are decoded in :mod:`recordings._records`; what a file holds (from
its summary, or from its data section where the summary lacks it) in
:mod:`recordings._layout`.

Reference: the MCAP format specification, https://mcap.dev/spec (records, opcodes, CRCs,
compression: zstd and lz4 frames).
"""

from __future__ import annotations

import mmap
import struct
import zlib
from dataclasses import dataclass
from typing import Final

import lz4.frame
import zstandard

from .errors import (
    CorruptRecordingError,
    NotARecordingError,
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
HDR = struct.Struct("<BQ")
_U16 = struct.Struct("<H").unpack_from
_U32 = struct.Struct("<I").unpack_from
_U64 = struct.Struct("<Q").unpack_from
MSG = struct.Struct("<HIQ")
_MSG_FULL = struct.Struct("<BQHIQ")  # record header and message header together
FOOTER_LEN: Final = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc
_MAX_DECOMPRESSED: Final = 1 << 32

# The message slots of a walk: channel id -> (log times, bodies).
Slots = dict[int, tuple[list[int], list[bytes]]]


def opname(op: int) -> str:
    """Return the record name of an opcode (``unknown (opcode 0x42)`` for others)."""
    return OPCODE_NAMES.get(op, f"unknown (opcode 0x{op:02x})")


class ShortError(Exception):
    """A field runs past the end of its record (internal)."""


class Cursor:
    """Little-endian field reader over ``buf[pos:end]``; raises ShortError past ``end``."""

    __slots__ = ("buf", "end", "pos")

    def __init__(self, buf: Buffer, pos: int, end: int) -> None:
        self.buf = buf
        self.pos = pos
        self.end = end

    def take(self, n: int) -> int:
        """Advance over ``n`` bytes and return where they start."""
        p = self.pos
        if n < 0 or p + n > self.end:
            raise ShortError
        self.pos = p + n
        return p

    def u8(self) -> int:
        """Read a uint8."""
        return int(self.buf[self.take(1)])

    def u16(self) -> int:
        """Read a uint16."""
        return int(_U16(self.buf, self.take(2))[0])

    def u32(self) -> int:
        """Read a uint32."""
        return int(_U32(self.buf, self.take(4))[0])

    def u64(self) -> int:
        """Read a uint64."""
        return int(_U64(self.buf, self.take(8))[0])

    def raw(self, n: int) -> bytes:
        """Read ``n`` bytes."""
        p = self.take(n)
        return bytes(self.buf[p : p + n])

    def string(self) -> str:
        """Read a uint32-prefixed UTF-8 string."""
        try:
            return self.raw(self.u32()).decode("utf-8")
        except UnicodeDecodeError:
            raise ShortError from None

    def bytes32(self) -> bytes:
        """Read uint32-prefixed bytes."""
        return self.raw(self.u32())

    def bytes64(self) -> bytes:
        """Read uint64-prefixed bytes."""
        return self.raw(self.u64())

    def str_map(self) -> dict[str, str]:
        """Read a ``Map<string, string>``."""
        size = self.u32()
        sub = Cursor(self.buf, self.take(size), self.pos)
        out: dict[str, str] = {}
        while sub.pos < sub.end:
            k = sub.string()
            out[k] = sub.string()
        return out

    def u16_u64_map(self) -> dict[int, int]:
        """Read a ``Map<uint16, uint64>``."""
        size = self.u32()
        sub = Cursor(self.buf, self.take(size), self.pos)
        out: dict[int, int] = {}
        while sub.pos < sub.end:
            k = sub.u16()
            out[k] = sub.u64()
        return out


@dataclass(frozen=True)
class ChunkRef:
    """Where a chunk is (``offset`` of its opcode byte) and what its index says of it."""

    offset: int
    start_ns: int
    end_ns: int
    compression: str
    uncompressed_size: int


def where(path: str, offset: int, what: str) -> str:
    """Return ``"<path>: <what> at byte <offset>"``."""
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


def record_end(buf: Buffer, path: str, offset: int, *, expect: int) -> int:
    """Return where the record an index points to ends, checking its opcode and length."""
    if offset + 9 > len(buf):
        raise CorruptRecordingError(where(path, offset, "an index points past the end of file"))
    op, length = HDR.unpack_from(buf, offset)
    if op != expect:
        raise CorruptRecordingError(
            where(path, offset, f"expected a {opname(expect)} record, found opcode 0x{op:02x}")
        )
    end = offset + 9 + length
    if end > len(buf):
        raise CorruptRecordingError(where(path, offset, "a record runs past the end of file"))
    return int(end)


def decompress(
    payload: bytes | bytearray | memoryview, compression: str, size: int, what: str
) -> bytes:
    """Return the records of a chunk from its stored bytes, checked against ``size``.

    ``what`` names the chunk in errors (``"f.mcap: chunk at byte 123"``).
    """
    if compression == "":
        return bytes(payload)
    if compression not in ("zstd", "lz4"):
        raise UnsupportedRecordingError(
            f"{what} uses compression {compression!r}; only zstd, lz4 and none are read"
        )
    if size > _MAX_DECOMPRESSED:
        raise CorruptRecordingError(f"{what} declares {size} bytes uncompressed")
    if compression == "zstd":
        try:
            return zstandard.ZstdDecompressor().decompress(payload, max_output_size=size)
        except zstandard.ZstdError as exc:
            raise CorruptRecordingError(f"{what} has bad zstd compression data ({exc})") from None
    try:
        dec = lz4.frame.LZ4FrameDecompressor()
        data = dec.decompress(payload, max_length=size)
        if not dec.eof:
            more = dec.decompress(b"", max_length=1)
            if more or not dec.eof:
                raise CorruptRecordingError(
                    f"{what}: its lz4 frame does not end after the {size} bytes its header says"
                )
    except RuntimeError as exc:  # lz4's only error for bad frames
        raise CorruptRecordingError(f"{what} has bad lz4 compression data ({exc})") from None
    return bytes(data)


def chunk_data(buf: Buffer, path: str, ref: ChunkRef) -> bytes:
    """Return the decompressed records of one chunk, with its CRC checked.

    Raises
    ------
    CorruptRecordingError
        On a bad CRC, bad compression data or impossible sizes, naming the chunk's offset.
    UnsupportedRecordingError
        For a compression other than zstd, lz4 or none.
    """
    if ref.compression == RUN:
        return bytes(buf[ref.offset : ref.offset + ref.uncompressed_size])
    rec_end = record_end(buf, path, ref.offset, expect=OP_CHUNK)
    cur = Cursor(buf, ref.offset + 9, rec_end)
    try:
        cur.u64()
        cur.u64()
        size = cur.u64()
        crc = cur.u32()
        compression = cur.string()
        n = cur.u64()
        p = cur.take(n)
    except ShortError:
        raise CorruptRecordingError(
            where(path, ref.offset, "chunk record too short for its fields")
        ) from None
    what = f"{path}: chunk at byte {ref.offset}"
    data = decompress(bytes(buf[p : p + n]), compression, size, what)
    if len(data) != size:
        raise CorruptRecordingError(
            f"{what} decompresses to {len(data)} bytes, its header says {size}"
        )
    if crc and zlib.crc32(data) != crc:
        raise CorruptRecordingError(
            f"{what} fails its CRC check (data damaged; header CRC {crc:#010x}, "
            f"computed {zlib.crc32(data):#010x})"
        )
    return data


def walk_chunk(data: bytes, path: str, chunk_offset: int, wanted: Slots) -> int:
    """Walk the records of a decompressed chunk and return how many messages it holds.

    Messages of the channels in ``wanted`` are appended to ``wanted[id] = (times, bodies)``.
    """
    pos, count = _walk_messages(data, wanted)
    if pos == len(data):
        return count
    # a short tail or a damaged record: the careful walk finds and names it
    return count + _walk_careful(data, path, chunk_offset, wanted, pos)


def _walk_messages(data: bytes, wanted: Slots) -> tuple[int, int]:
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


def _walk_careful(data: bytes, path: str, chunk_offset: int, wanted: Slots, pos: int) -> int:
    count = 0
    for op, body, nxt in chunk_records(data, path, chunk_offset, pos):
        if op == OP_MESSAGE:
            count += 1
            ch, _, t = MSG.unpack_from(data, body)
            slot = wanted.get(ch)
            if slot is not None:
                slot[0].append(t)
                slot[1].append(data[body + 22 : nxt])
    return count


def chunk_records(
    data: bytes, path: str, chunk_offset: int, pos: int = 0
) -> list[tuple[int, int, int]]:
    """Return ``(opcode, body start, end)`` of each record of a chunk's records.

    Raises
    ------
    CorruptRecordingError
        When a record runs past the chunk's end or a message is shorter than its header.
    """
    n = len(data)
    out: list[tuple[int, int, int]] = []
    hdr = HDR.unpack_from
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
                f"{path}: chunk at byte {chunk_offset}: a {opname(op)} "
                f"record at offset {pos} of its records runs past the chunk's end"
            )
        if op == OP_MESSAGE and length < 22:
            raise CorruptRecordingError(
                f"{path}: chunk at byte {chunk_offset}: message record at offset {pos} "
                f"is {length} bytes, shorter than its header"
            )
        out.append((op, body, nxt))
        pos = nxt
    return out
