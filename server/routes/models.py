"""``/api/models``: upload (JSON document or multipart file), list, fetch, delete."""

from __future__ import annotations

import json
from typing import Any

from fastapi import APIRouter, Depends, Request, Response
from starlette.datastructures import UploadFile

from ..auth import require_token
from ..schemas import ModelDetail, ModelSummary
from ..services.errors import BadRequestError, PayloadTooLargeError, UnsupportedMediaError
from ..services.hub import Hub
from ..services.models import parse_document, parse_upload

router = APIRouter(prefix="/api/models", tags=["models"])

_UPLOAD_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "content": {
            "application/json": {
                "schema": {
                    "type": "object",
                    "description": "A model document, CONTRACT section 2 (modescope.model/1).",
                }
            },
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"],
                    "properties": {
                        "file": {
                            "type": "string",
                            "format": "binary",
                            "description": ".json document, MATLAB .mat (idss export) or .npz",
                        }
                    },
                }
            },
        },
    }
}


async def _read_limited(request: Request, limit: int) -> bytes:
    size = int(request.headers.get("content-length") or 0)
    if size > limit:
        raise PayloadTooLargeError(
            f"the upload has {size} bytes, above this server's limit of {limit} bytes"
        )
    body = bytearray()
    async for chunk in request.stream():
        body.extend(chunk)
        if len(body) > limit:
            raise PayloadTooLargeError(f"the upload exceeds this server's limit of {limit} bytes")
    return bytes(body)


@router.post(
    "",
    status_code=201,
    summary="Upload a model",
    dependencies=[Depends(require_token)],
    openapi_extra=_UPLOAD_BODY,
    responses={400: {}, 401: {}, 409: {}, 413: {}, 415: {}, 422: {}},
)
async def upload_model(request: Request) -> ModelSummary:
    """Validate (shapes, finite values, stability, observability) and store a model."""
    hub: Hub = request.app.state.hub
    limit = hub.settings.max_upload_bytes
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype == "application/json":
        data = await _read_limited(request, limit)
        try:
            doc = json.loads(data)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise BadRequestError(f"the request body is not valid JSON: {exc}") from None
        model = parse_document(doc)
        extra = doc if isinstance(doc, dict) else {}
    elif ctype == "multipart/form-data":
        size = int(request.headers.get("content-length") or 0)
        if size > limit:
            raise PayloadTooLargeError(
                f"the upload has {size} bytes, above this server's limit of {limit} bytes"
            )
        async with request.form(max_part_size=limit) as form:
            upload = form.get("file")
            if not isinstance(upload, UploadFile):
                raise BadRequestError("the multipart form has no file field named 'file'")
            data = await upload.read(limit + 1)
            filename = upload.filename or "upload"
        if len(data) > limit:
            raise PayloadTooLargeError(f"the upload exceeds this server's limit of {limit} bytes")
        model, extra = parse_upload(data, filename)
    else:
        raise UnsupportedMediaError(
            f"send the model as application/json or multipart/form-data, not {ctype or 'nothing'}"
        )
    entry = hub.models.add(model, extra=extra)
    return ModelSummary(**entry.summary)


@router.get("", summary="List models")
async def list_models(request: Request) -> list[ModelSummary]:
    """Every stored model's summary."""
    hub: Hub = request.app.state.hub
    return [ModelSummary(**s) for s in hub.models.list()]


@router.get("/{model_id}", summary="Fetch a model", responses={404: {}})
async def get_model(model_id: str, request: Request) -> ModelDetail:
    """Return the model document and its summary."""
    hub: Hub = request.app.state.hub
    entry = hub.models.get(model_id)
    return ModelDetail(id=entry.id, document=entry.document, summary=ModelSummary(**entry.summary))


@router.delete(
    "/{model_id}",
    status_code=204,
    summary="Delete a model",
    dependencies=[Depends(require_token)],
    responses={401: {}, 404: {}},
)
async def delete_model(model_id: str, request: Request) -> Response:
    """Remove a model from the store."""
    hub: Hub = request.app.state.hub
    hub.models.delete(model_id)
    return Response(status_code=204)
