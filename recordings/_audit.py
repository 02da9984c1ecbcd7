"""Does a summary tell the truth? Its counts and indexes against the data section.

A reader trusts the summary to open a file quickly; :func:`audit` (behind
``Recording.check``) scans the data section, every chunk opened, and compares what it
holds with what the summary says: Statistics (every count, the time span, the messages per
channel), the Chunk, Attachment and Metadata Indexes, and the repeated Schemas and
Channels. Reference: the MCAP format specification, https://mcap.dev/spec ("Statistics").
"""

from __future__ import annotations

from ._decode import Signal
from ._layout import Layout, scan
from ._mcap import Buffer
from ._records import attachment_at
from ._source import ChunkSource
from .errors import CorruptRecordingError, RecordingError, TruncatedRecordingError


def check(
    src: ChunkSource, sigs: list[Signal], alarm_channels: set[int], alarm_topic: str
) -> RecordingError | None:
    """Return the first damage of a recording, or None: what ``Recording.check`` does.

    The summary is audited, every chunk read and its signal messages decoded, the alarm
    log parsed and every attachment's CRC checked.
    """
    if src.damage is not None:
        return src.damage
    if not src.layout.complete:
        return TruncatedRecordingError(
            f"{src.path}: the file has no footer (truncated, or still being written)"
        )
    try:
        found = audit(src.buf, src.path, src.layout)
        if found is not None:
            return found
        for _ in src.decoded(sigs, None, None):
            pass
        if src.damage is not None:
            return src.damage
        src.alarms(alarm_channels, alarm_topic)
        for a in src.layout.attachments:
            attachment_at(src.buf, src.path, a.offset)
    except RecordingError as exc:
        return exc
    return None


def audit(buf: Buffer, path: str, layout: Layout) -> RecordingError | None:
    """Return the first disagreement between the summary and the data section, or None.

    A file without a summary (its layout came from its data section) has nothing to
    disagree with. Damage met while scanning is returned as it is.
    """
    summary = layout.summary
    if summary is None:
        return None
    data = Layout(complete=True)
    try:
        scan(buf, path, data, salvage=False, open_chunks=True, stop=summary.start)
    except RecordingError as exc:
        return exc
    found: list[str] = []
    st = summary.statistics
    if st is not None:
        held = {
            "messages": (st.message_count, data.message_count or 0),
            "chunks": (st.chunk_count, len(data.chunk_offsets)),
            "schemas": (st.schema_count, len(data.schemas)),
            "channels": (st.channel_count, len(data.channels)),
            "attachments": (st.attachment_count, len(data.attachments)),
            "metadata records": (st.metadata_count, len(data.metadata)),
        }
        found += [
            f"its Statistics count {said} {what}, the data section holds {real}"
            for what, (said, real) in held.items()
            if said != real
        ]
        if st.message_count and data.message_count:
            span = (st.message_start_time, st.message_end_time)
            real_span = (data.start_ns, data.end_ns)
            if span != real_span:
                found.append(f"its Statistics span {span} ns, the messages span {real_span} ns")
        if st.channel_message_counts and st.channel_message_counts != data.channel_counts:
            found.append(
                f"its Statistics count {st.channel_message_counts} messages per channel, "
                f"the data section holds {data.channel_counts}"
            )
    indexed = sorted(ci.chunk_start_offset for ci in summary.chunk_indexes)
    if indexed and indexed != sorted(data.chunk_offsets):
        found.append(
            f"it indexes {len(indexed)} chunks, the data section holds "
            f"{len(data.chunk_offsets)} (or at other offsets)"
        )
    if summary.attachment_indexes and len(summary.attachment_indexes) != len(data.attachments):
        found.append(
            f"it indexes {len(summary.attachment_indexes)} attachments, "
            f"the data section holds {len(data.attachments)}"
        )
    if summary.metadata_indexes and len(summary.metadata_indexes) != len(data.metadata):
        found.append(
            f"it indexes {len(summary.metadata_indexes)} metadata records, "
            f"the data section holds {len(data.metadata)}"
        )
    for group, said, real in (
        ("schema", summary.schemas, data.schemas),
        ("channel", summary.channels, data.channels),
    ):
        for i, r in said.items():
            if real.get(i) != r:
                found.append(f"its {group} {i} is not the data section's {group} {i}")
    if not found:
        return None
    return CorruptRecordingError(
        f"{path}: the summary at byte {summary.start} disagrees with the data section: "
        + "; ".join(found)
    )
