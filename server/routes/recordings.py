"""``/api/recordings``: upload an MCAP or frame file (streamed, size-bounded), list, fetch."""

from __future__ import annotations

from collections.abc import AsyncIterator

from fastapi import APIRouter, Depends, Request
from starlette.datastructures import UploadFile

from ..auth import require_token
from ..schemas import RecordingSummary, errors
from ..services.errors import InvalidInputError
from ._deps import HubDep
from ._uploads import check_multipart, file_field, multipart_form, text_field

router = APIRouter(prefix="/api/recordings", tags=["recordings"])

_UPLOAD_BODY = multipart_form(
    ["file"],
    {
        "file": {
            "type": "string",
            "format": "binary",
            "description": "an .mcap recording, or a frame file (.gwf, .h5, "
            ".hdf5, .csv, .npz) converted into one",
        },
        "suspension": {
            "type": "string",
            "description": "frame files: the suspension (e.g. WE); required",
        },
        "rate": {
            "type": "number",
            "description": "frame files: the recording's rate, Hz (default 50)",
        },
        "channels": {
            "type": "string",
            "description": "frame files: channel map, TOML text, one line "
            'per signal (xLvdt = "V1:Sa_WE_F0_LVDT_X_500Hz"); default: '
            "the built-in pattern for the suspension",
        },
    },
)


def _rate(text: str | None) -> float | None:
    if text is None or not text.strip():
        return None
    try:
        return float(text)
    except ValueError:
        raise InvalidInputError(f"rate is {text!r}: it must be a number of Hz") from None


def _chunks(upload: UploadFile) -> AsyncIterator[bytes]:
    async def gen() -> AsyncIterator[bytes]:
        while chunk := await upload.read(1 << 20):
            yield chunk

    return gen()


@router.post(
    "",
    status_code=201,
    summary="Upload an MCAP recording or a frame file to convert into one",
    dependencies=[Depends(require_token)],
    openapi_extra=_UPLOAD_BODY,
    responses=errors(400, 401, 413, 415, 422),
)
async def upload_recording(request: Request, hub: HubDep) -> RecordingSummary:
    """Store an MCAP file, or convert a frame file into one; validate with the reader."""
    limit = hub.settings.max_upload_bytes
    check_multipart(request, limit, "recording")
    # Starlette spools file parts to a temporary file on disk, never all in memory.
    async with request.form(max_files=1) as form:
        upload = file_field(form)
        summary = await hub.recordings.add_upload(
            _chunks(upload),
            upload.filename or "upload.mcap",
            suspension=text_field(form, "suspension"),
            rate_hz=_rate(text_field(form, "rate")),
            channels_toml=text_field(form, "channels"),
        )
    return RecordingSummary(**summary)


@router.get("", summary="List recordings (the demo ones included)")
async def list_recordings(hub: HubDep) -> list[RecordingSummary]:
    """Every stored recording."""
    return [RecordingSummary(**s) for s in hub.recordings.list()]


@router.get("/{recording_id}", summary="One recording's summary", responses=errors(404, 422))
async def get_recording(recording_id: str, hub: HubDep) -> RecordingSummary:
    """Return the summary of one recording."""
    return RecordingSummary(**hub.recordings.get(recording_id))
