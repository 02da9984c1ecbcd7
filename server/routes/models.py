"""``/api/models``: upload (JSON document or multipart file), list, fetch, delete."""

from __future__ import annotations

import json
from typing import Any

from fastapi import APIRouter, Depends, Query, Request, Response
from pydantic import BaseModel, ConfigDict, Field

from ..auth import require_token
from ..messages import ComplexMatrix
from ..schemas import MODEL_DOCUMENT_SCHEMA, ModelDetail, ModelSummary, errors
from ..services.errors import BadRequestError, PayloadTooLargeError, UnsupportedMediaError
from ..services.models import (
    DEFAULT_RESPONSE_POINTS,
    MAX_RESPONSE_POINTS,
    frequency_grid,
    model_response,
    parse_json_upload,
    parse_upload,
)
from ._deps import HubDep
from ._uploads import file_field, read_file

router = APIRouter(prefix="/api/models", tags=["models"])

_UPLOAD_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "content": {
            "application/json": {
                "schema": {
                    "anyOf": [
                        MODEL_DOCUMENT_SCHEMA,
                        {
                            "type": "object",
                            "description": "What GET /api/models/{id} answers, uploaded "
                            "again as it is: the document inside, the summary's "
                            "identification fields kept.",
                            "required": ["document"],
                            "properties": {
                                "id": {"type": "string"},
                                "document": MODEL_DOCUMENT_SCHEMA,
                                "summary": {"type": "object"},
                            },
                        },
                    ]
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
    responses=errors(400, 401, 409, 413, 415, 422),
)
async def upload_model(request: Request, hub: HubDep) -> ModelSummary:
    """Validate (shapes, finite values, stability, observability) and store a model."""
    limit = hub.settings.max_upload_bytes
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype == "application/json":
        data = await _read_limited(request, limit)
        try:
            doc = json.loads(data)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise BadRequestError(f"the request body is not valid JSON: {exc}") from None
        model, extra = parse_json_upload(doc)
    elif ctype == "multipart/form-data":
        size = int(request.headers.get("content-length") or 0)
        if size > limit:
            raise PayloadTooLargeError(
                f"the upload has {size} bytes, above this server's limit of {limit} bytes"
            )
        async with request.form(max_part_size=limit) as form:
            upload = file_field(form)
            data = await read_file(upload, limit)
            filename = upload.filename or "upload"
        model, extra = parse_upload(data, filename)
    else:
        raise UnsupportedMediaError(
            f"send the model as application/json or multipart/form-data, not {ctype or 'nothing'}"
        )
    entry = hub.models.add(model, extra=extra)
    return ModelSummary(**entry.summary)


@router.get("", summary="List models")
async def list_models(hub: HubDep) -> list[ModelSummary]:
    """Every stored model's summary."""
    return [ModelSummary(**s) for s in hub.models.list()]


@router.get("/{model_id}", summary="Fetch a model", responses=errors(404, 422))
async def get_model(model_id: str, hub: HubDep) -> ModelDetail:
    """Return the model document and its summary."""
    entry = hub.models.get(model_id)
    return ModelDetail(id=entry.id, document=entry.document, summary=ModelSummary(**entry.summary))


class ResponseMode(BaseModel):
    """One mode of the model and the rows of ``modal_response`` that are its states."""

    model_config = ConfigDict(frozen=True)

    index: int
    frequency_hz: float | None
    damping_ratio: float | None
    is_real: bool
    states: list[int]


class ModelResponse(BaseModel):
    """A model's Bode matrix and its actuator-to-modal-state responses (the paper's Fig. 6)."""

    model_config = ConfigDict(frozen=True)

    model: str
    freq_hz: list[float]
    inputs: list[str]
    outputs: list[str]
    response: ComplexMatrix = Field(
        description="C (zI - A)^-1 B + D at z = exp(2 pi i f dt), (n_outputs, n_inputs, n_freq)."
    )
    modal_response: ComplexMatrix = Field(
        description="From each input to each estimated modal state, (n_states, n_inputs, n_freq)."
    )
    modes: list[ResponseMode]


@router.get(
    "/{model_id}/response",
    summary="A model's frequency responses",
    responses=errors(404, 422),
)
async def get_model_response(
    model_id: str,
    hub: HubDep,
    # the bounds are documented here and enforced, with their sentences, by frequency_grid
    f_min_hz: float | None = Query(
        None,
        description="Lowest frequency, Hz (default max(1e-3, f_max_hz / 2000)), below f_max_hz.",
        json_schema_extra={"exclusiveMinimum": 0},
    ),
    f_max_hz: float | None = Query(
        None,
        description="Highest frequency, Hz, at most Nyquist (default 0.45 x sample rate).",
        json_schema_extra={"exclusiveMinimum": 0},
    ),
    n: int = Query(
        DEFAULT_RESPONSE_POINTS,
        description=f"Number of log-spaced frequencies, 2 to {MAX_RESPONSE_POINTS}.",
        json_schema_extra={"minimum": 2, "maximum": MAX_RESPONSE_POINTS},
    ),
) -> ModelResponse:
    """Return the model's own Bode matrix and Fig. 6 (input to each estimated modal state).

    What the dashboard draws for a model before any session has run; a session's ``bode``
    frames then add the measured transfer functions.
    """
    entry = hub.models.get(model_id)
    freq_hz = frequency_grid(entry.model.sample_rate_hz, f_min_hz=f_min_hz, f_max_hz=f_max_hz, n=n)
    return ModelResponse(model=entry.id, **model_response(entry.model, freq_hz))


@router.delete(
    "/{model_id}",
    status_code=204,
    summary="Delete a model",
    dependencies=[Depends(require_token)],
    responses=errors(401, 404, 422),
)
async def delete_model(model_id: str, hub: HubDep) -> Response:
    """Remove a model from the store."""
    hub.models.delete(model_id)
    return Response(status_code=204)
