"""The summary section of an MCAP file: its records by group, and which groups are whole.

Reference: the MCAP format specification, https://mcap.dev/spec ("Summary Section",
"Footer", "Statistics").
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field

from . import _mcap
from . import _records as rec
from ._mcap import MAGIC, Buffer
from .errors import CorruptRecordingError


@dataclass
class Summary:
    """The records of a summary section, by group (each possibly empty), and its start."""

    start: int = 0
    schemas: dict[int, rec.Schema] = field(default_factory=dict)
    channels: dict[int, rec.Channel] = field(default_factory=dict)
    chunk_indexes: list[rec.ChunkIndex] = field(default_factory=list)
    attachment_indexes: list[rec.AttachmentIndex] = field(default_factory=list)
    metadata_indexes: list[rec.MetadataIndex] = field(default_factory=list)
    statistics: rec.Statistics | None = None


def footer(buf: Buffer) -> int | None:
    """Return the offset of the footer record, or None when the file has none."""
    size = len(buf)
    if size < len(MAGIC) * 2 + _mcap.FOOTER_LEN or bytes(buf[-len(MAGIC) :]) != MAGIC:
        return None
    foot = size - len(MAGIC) - _mcap.FOOTER_LEN
    op, length = _mcap.HDR.unpack_from(buf, foot)
    return foot if op == _mcap.OP_FOOTER and length == 20 else None


def read_summary(buf: Buffer, path: str) -> tuple[Summary | None, int]:
    """Return the summary section's records (None without one) and where it starts."""
    foot = footer(buf)
    if foot is None:
        return None, 0
    start, offsets_start, crc = struct.unpack_from("<QQI", buf, foot + 9)
    if start == 0:
        return None, 0  # no summary: scan
    if not len(MAGIC) <= start <= foot or not (
        offsets_start == 0 or start <= offsets_start <= foot
    ):
        raise CorruptRecordingError(
            _mcap.where(path, foot, f"footer points to a summary at byte {start}")
        )
    if crc and zlib.crc32(bytes(buf[start : foot + 9 + 16])) != crc:
        raise CorruptRecordingError(_mcap.where(path, start, "summary section fails its CRC check"))
    summary = Summary(start=start)
    end = foot if offsets_start == 0 else offsets_start
    pos = start
    while pos < end:
        if pos + 9 > end:
            raise CorruptRecordingError(
                _mcap.where(path, pos, "summary ends inside a record header")
            )
        op, length = _mcap.HDR.unpack_from(buf, pos)
        nxt = pos + 9 + length
        if nxt > end:
            raise CorruptRecordingError(
                _mcap.where(path, pos, f"summary {_mcap.opname(op)} record overruns")
            )
        r = rec.decode(buf, op, pos + 9, nxt, path, pos)
        if isinstance(r, rec.Schema):
            summary.schemas[r.id] = r
        elif isinstance(r, rec.Channel):
            summary.channels[r.id] = r
        elif isinstance(r, rec.ChunkIndex):
            summary.chunk_indexes.append(r)
        elif isinstance(r, rec.AttachmentIndex):
            summary.attachment_indexes.append(r)
        elif isinstance(r, rec.MetadataIndex):
            summary.metadata_indexes.append(r)
        elif isinstance(r, rec.Statistics):
            summary.statistics = r
        pos = nxt
    return summary, start


@dataclass(frozen=True)
class Known:
    """Which groups a summary holds whole (what it lacks is found in the data section)."""

    chunks: bool
    attachments: bool
    metadata: bool
    channels: bool
    counts: bool

    @property
    def everything(self) -> bool:
        return self.chunks and self.attachments and self.metadata and self.channels and self.counts

    @staticmethod
    def of(summary: Summary) -> Known:
        """Judge a summary: by its Statistics' counts, else by which groups it has at all.

        Without Statistics a group is taken as whole when present (a writer writes an
        index for every record or none); with them, when the counts match. Channels are
        whole when every channel id that the Statistics and Chunk Indexes name is there.
        """
        st = summary.statistics
        n_chunks = len(summary.chunk_indexes)
        needed = set(st.channel_message_counts) if st is not None else set()
        for ci in summary.chunk_indexes:
            needed.update(ci.message_index_offsets)
        schemas = {c.schema_id for c in summary.channels.values()} - {0}
        channels = needed <= set(summary.channels) and schemas <= set(summary.schemas)
        if st is None:
            return Known(
                chunks=n_chunks > 0,
                attachments=bool(summary.attachment_indexes),
                metadata=bool(summary.metadata_indexes),
                channels=channels and bool(summary.channels),
                counts=False,
            )
        return Known(
            chunks=st.chunk_count == n_chunks and (n_chunks > 0 or st.message_count == 0),
            attachments=st.attachment_count == len(summary.attachment_indexes),
            metadata=st.metadata_count == len(summary.metadata_indexes),
            channels=channels
            and st.channel_count <= len(summary.channels)
            and st.schema_count <= len(summary.schemas),
            counts=True,
        )
