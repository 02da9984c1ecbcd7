"""The public records of an opened recording: its attachments and its channels."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from ._records import Channel, Schema


@dataclass(frozen=True)
class Attachment:
    """An attachment of a recording (its data via :meth:`Recording.attachment`)."""

    name: str
    media_type: str
    log_time_ns: int
    create_time_ns: int
    size: int


@dataclass(frozen=True)
class ChannelInfo:
    """A channel of a recording and its schema (``schema_name`` empty when schemaless)."""

    id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]
    schema_id: int
    schema_name: str
    schema_encoding: str
    schema_data: bytes


def channel_infos(
    channels: Mapping[int, Channel], schemas: Mapping[int, Schema]
) -> tuple[ChannelInfo, ...]:
    """Return every channel with its schema, by channel id."""
    none = Schema(0, "", "", b"")
    out = []
    for c in sorted(channels.values(), key=lambda c: c.id):
        s = schemas.get(c.schema_id, none)
        out.append(
            ChannelInfo(
                c.id,
                c.topic,
                c.message_encoding,
                dict(c.metadata),
                c.schema_id,
                s.name,
                s.encoding,
                s.data,
            )
        )
    return tuple(out)
