"""``/api/identifications``: N4SID jobs on stored recordings, in a worker process."""

from __future__ import annotations

from fastapi import APIRouter, Depends

from ..auth import require_token
from ..schemas import IdentificationRequest, IdentificationStatus, errors
from ._deps import HubDep

router = APIRouter(prefix="/api/identifications", tags=["identifications"])


@router.post(
    "",
    status_code=202,
    summary="Identify a model from recordings",
    dependencies=[Depends(require_token)],
    responses=errors(400, 401, 404, 422),
)
async def start_identification(body: IdentificationRequest, hub: HubDep) -> IdentificationStatus:
    """Queue an N4SID job; the recordings are identified together (one segment each)."""
    job = hub.identifications.submit(
        body.recordings, body.inputs, body.outputs, body.order, body.name
    )
    return IdentificationStatus(**job.view())


@router.get("/{job_id}", summary="Identification progress", responses=errors(404, 422))
async def get_identification(job_id: str, hub: HubDep) -> IdentificationStatus:
    """Return state, progress (0..1), the stored model's id when done, or the error."""
    return IdentificationStatus(**hub.identifications.get(job_id).view())


@router.delete(
    "/{job_id}",
    summary="Cancel an identification",
    dependencies=[Depends(require_token)],
    responses=errors(401, 404, 409, 422),
)
async def cancel_identification(job_id: str, hub: HubDep) -> IdentificationStatus:
    """Stop a queued or running job (its worker process is terminated)."""
    job = await hub.identifications.cancel(job_id)
    return IdentificationStatus(**job.view())
