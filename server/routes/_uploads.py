"""What every multipart upload route checks and reads: the pre-check, the file, text fields."""

from __future__ import annotations

from typing import Any

from fastapi import Request
from starlette.datastructures import FormData, UploadFile

from ..services.errors import BadRequestError, PayloadTooLargeError, UnsupportedMediaError

__all__ = ["check_multipart", "file_field", "multipart_form", "read_file", "text_field"]

#: Room for the multipart framing and the small text fields beside the file.
FORM_OVERHEAD_BYTES = 64 * 1024


def multipart_form(required: list[str], properties: dict[str, Any]) -> dict[str, Any]:
    """Return an upload route's ``openapi_extra``: a required multipart form of these fields."""
    schema = {"type": "object", "required": required, "properties": properties}
    return {
        "requestBody": {"required": True, "content": {"multipart/form-data": {"schema": schema}}}
    }


def check_multipart(request: Request, limit: int, what: str) -> None:
    """Refuse a body that is not multipart, or whose declared length is above ``limit``.

    ``what`` names the upload in the sentence ("recording", "reference").
    """
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype != "multipart/form-data":
        raise UnsupportedMediaError(f"upload the {what} as multipart/form-data, field 'file'")
    size = int(request.headers.get("content-length") or 0)
    if size > limit + FORM_OVERHEAD_BYTES:
        raise PayloadTooLargeError(
            f"the upload has {size} bytes, above this server's limit of {limit} bytes"
        )


def file_field(form: FormData) -> UploadFile:
    """Return the form's file part ``file``; a form without one is a 400."""
    upload = form.get("file")
    if not isinstance(upload, UploadFile):
        raise BadRequestError("the multipart form has no file field named 'file'")
    return upload


async def read_file(upload: UploadFile, limit: int) -> bytes:
    """Read a file part whole; one above ``limit`` bytes is a 413."""
    data = await upload.read(limit + 1)
    if len(data) > limit:
        raise PayloadTooLargeError(f"the upload exceeds this server's limit of {limit} bytes")
    return data


def text_field(form: FormData, key: str) -> str | None:
    """Return the text field ``key`` (None when absent); a file in its place is a 400.

    Forms parsed with ``max_files=1`` refuse a second file part before this is reached;
    the check is what a form parsed without that bound would need.
    """
    value = form.get(key)
    if value is None:
        return None
    if not isinstance(value, str):
        raise BadRequestError(f"the form field {key!r} is text, not a file")
    return value
