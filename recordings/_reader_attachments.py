"""What a recording carries beside its signals: attachments and the model document.

:class:`recordings.reader.Recording` answers through these functions; they read the
attachment records the layout indexed, CRC checked.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import orjson

from . import _layout, _mcap, _records
from ._types import Attachment
from .errors import InvalidMessageError, UnknownSignalError
from .schema import MODEL_MEDIA_TYPE


def public_attachments(layout: _layout.Layout) -> tuple[Attachment, ...]:
    """Return the layout's attachment references as public :class:`Attachment` records."""
    return tuple(
        Attachment(a.name, a.media_type, a.log_time_ns, a.create_time_ns, a.size)
        for a in layout.attachments
    )


def attachment_data(buf: _mcap.Buffer, path: str, layout: _layout.Layout, name: str) -> bytes:
    """Return the data of the attachment called ``name``, its CRC checked.

    Raises
    ------
    UnknownSignalError
        When there is no such attachment.
    CorruptRecordingError
        When its record is damaged.
    """
    for ref in layout.attachments:
        if ref.name == name:
            return _records.attachment_at(buf, path, ref.offset).data
    names = ", ".join(a.name for a in layout.attachments) or "none"
    raise UnknownSignalError(f"{path}: no attachment {name!r} (attachments: {names})")


def model_document(
    path: str, attachments: Sequence[Attachment], data: Callable[[str], bytes]
) -> dict[str, Any] | None:
    """Return the last JSON model document among ``attachments``, or None.

    ``data`` reads an attachment by name.

    Raises
    ------
    InvalidMessageError
        When the last model attachment is not valid JSON.
    """
    for a in reversed(attachments):
        if a.media_type == MODEL_MEDIA_TYPE:
            try:
                doc = orjson.loads(data(a.name))
            except orjson.JSONDecodeError as exc:
                raise InvalidMessageError(
                    f"{path}: attachment {a.name!r} is not valid JSON: {exc}"
                ) from None
            if isinstance(doc, dict):
                return doc
    return None
