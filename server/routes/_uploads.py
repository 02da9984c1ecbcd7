"""What every multipart upload route checks before it reads a byte of the body."""

from __future__ import annotations

from fastapi import Request

from ..services.errors import PayloadTooLargeError, UnsupportedMediaError

__all__ = ["check_multipart"]

#: Room for the multipart framing and the small text fields beside the file.
FORM_OVERHEAD_BYTES = 64 * 1024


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
