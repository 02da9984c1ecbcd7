"""``/api/references``: diaggui (DTT XML) references of a suspension; model comparison."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Query, Request, Response

from ..auth import require_token
from ..schemas import (
    CellScore,
    ModelComparison,
    ReferenceDetail,
    ReferenceSummary,
    errors,
)
from ..services.references import COHERENCE_THRESHOLD, check_reference, compare_model
from ._deps import HubDep
from ._uploads import check_multipart, file_field, multipart_form, read_file, text_field

router = APIRouter(tags=["references"])

_UPLOAD_BODY = multipart_form(
    ["file", "suspension"],
    {
        "file": {
            "type": "string",
            "format": "binary",
            "description": "a diaggui (DTT) .xml file with transfer functions",
        },
        "suspension": {"type": "string", "description": "e.g. WE"},
        "channels": {
            "type": "string",
            "description": "channel map, TOML text (as for frame files); "
            "default: the built-in pattern for the suspension",
        },
    },
)


@router.post(
    "/api/references",
    status_code=201,
    summary="Upload a diaggui (DTT XML) transfer-function reference",
    dependencies=[Depends(require_token)],
    openapi_extra=_UPLOAD_BODY,
    responses=errors(400, 401, 413, 415, 422),
)
async def upload_reference(request: Request, hub: HubDep) -> ReferenceSummary:
    """Read the file's transfer functions (and coherences) and store them."""
    limit = hub.settings.max_upload_bytes
    check_multipart(request, limit, "reference")
    async with request.form(max_files=1, max_part_size=limit) as form:
        upload = file_field(form)
        data = await read_file(upload, limit)
        filename = upload.filename or "reference.xml"
        suspension = text_field(form, "suspension") or ""
        channels = text_field(form, "channels") or ""
    summary = hub.references.add_upload(
        data, filename, suspension=suspension, channels_toml=channels
    )
    return ReferenceSummary(**summary)


@router.get("/api/references", summary="List references")
async def list_references(hub: HubDep) -> list[ReferenceSummary]:
    """Every stored reference's summary."""
    return [ReferenceSummary(**s) for s in hub.references.list()]


@router.get(
    "/api/references/{reference_id}", summary="Fetch a reference", responses=errors(404, 422)
)
async def get_reference(reference_id: str, hub: HubDep) -> ReferenceDetail:
    """Return the summary and the transfer functions, cell by cell."""
    stored = hub.references.get(reference_id)
    return ReferenceDetail(summary=ReferenceSummary(**stored["summary"]), cells=stored["cells"])


@router.delete(
    "/api/references/{reference_id}",
    status_code=204,
    summary="Delete a reference",
    dependencies=[Depends(require_token)],
    responses=errors(401, 404, 422),
)
async def delete_reference(reference_id: str, hub: HubDep) -> Response:
    """Remove a reference from the store."""
    hub.references.delete(reference_id)
    return Response(status_code=204)


@router.get(
    "/api/models/{model_id}/compare",
    summary="Score a model against a reference",
    responses=errors(404, 422),
    tags=["models"],
)
async def compare(
    model_id: str,
    hub: HubDep,
    reference: str = Query(..., description="The reference's id."),
) -> ModelComparison:
    """Weighted RMS log-magnitude (dB) and phase (degrees) error per cell (output, input).

    A reference of another suspension than the model's is refused (422); ``warnings`` says
    what the comparison leaves out (unmapped channels, cells the model lacks).

    Over each cell's coherent band: the reference's frequencies below the model's Nyquist
    frequency whose coherence is at least 0.9 (all of them when the file
    has no coherence), weighted by the coherence.
    """
    entry = hub.models.get(model_id)
    ref = hub.references.get(reference)
    suspension = str(entry.summary.get("suspension") or "")
    notes = check_reference(suspension, entry.model, ref)
    cells = compare_model(entry.model, ref)
    return ModelComparison(
        model=entry.id,
        reference=ref["summary"]["id"],
        coherence_threshold=COHERENCE_THRESHOLD,
        cells=[CellScore(**c) for c in cells],
        warnings=notes,
    )
