"""``/api/models/{id}/controller``: the LQG regulator of a stored model, and its exports."""

from __future__ import annotations

import asyncio
from typing import Any

from fastapi import APIRouter, Depends, Query
from fastapi.responses import JSONResponse

import observer

from ..auth import require_token
from ..schemas import errors
from ..schemas_controller import ControllerDesign, ControllerRequest
from ..services.controller import DesignRequest, design_controller, design_view
from ._deps import HubDep

router = APIRouter(prefix="/api/models", tags=["controller"])

_RATE = Query(None, gt=0, le=1e6, description="Export rate, Hz (default: the design's).")


@router.post(
    "/{model_id}/controller",
    status_code=201,
    summary="Design the LQG regulator of a model",
    dependencies=[Depends(require_token)],
    responses=errors(400, 401, 404, 422),
)
async def design(model_id: str, body: ControllerRequest, hub: HubDep) -> ControllerDesign:
    """Design a discrete LQG regulator on the model's own K.

    A target damping (or a weight) per mode and an effort limit per coil; answers the
    closed-loop poles, each mode's damping against the SISO velocity loops, the disk
    margins, the band RMS per sensor and the export links. Refused with a sentence (422)
    for a model without K, weights of the wrong size, a target outside (0, 1], an
    unobservable or unstabilisable model, or an unstable or non-robust loop.
    """
    stored = hub.models.get(model_id)
    req = DesignRequest(
        target_damping=body.target_damping,
        mode_weights=body.mode_weights,
        effort_limits=body.effort_limits,
        export_rate_hz=body.export_rate_hz,
        min_disk_margin=body.min_disk_margin,
        band_hz=body.band_hz,
    )
    # a second or two of numerics: off the event loop, which serves the websockets
    d = await asyncio.to_thread(design_controller, stored, req)
    hub.controllers.add(d)
    return ControllerDesign(**design_view(d))


def _download(doc: dict[str, Any], name: str) -> JSONResponse:
    return JSONResponse(doc, headers={"Content-Disposition": f'attachment; filename="{name}"'})


@router.get(
    "/{model_id}/controller/{design_id}/statespace",
    summary="A designed controller as discrete state-space JSON",
    responses=errors(404, 422),
)
async def statespace(
    model_id: str, design_id: str, hub: HubDep, rate_hz: float | None = _RATE
) -> JSONResponse:
    """``x[k+1] = A x + B y``, ``u = C x + D y`` from the sensors to the coils."""
    d = hub.controllers.get(model_id, design_id)
    doc = await asyncio.to_thread(observer.controller_document, d.lqg.controller, rate_hz)
    return _download(doc, f"controller-{design_id}-statespace.json")


@router.get(
    "/{model_id}/controller/{design_id}/sos",
    summary="A designed controller as second-order sections per coil/sensor pair",
    responses=errors(404, 422),
)
async def sos(
    model_id: str, design_id: str, hub: HubDep, rate_hz: float | None = _RATE
) -> JSONResponse:
    """One SOS cascade (scipy layout) from each sensor to each coil, at ``rate_hz``."""
    d = hub.controllers.get(model_id, design_id)
    secs = await asyncio.to_thread(observer.controller_sections, d.lqg.controller, rate_hz)
    return _download(secs.to_document(), f"controller-{design_id}-sos.json")
