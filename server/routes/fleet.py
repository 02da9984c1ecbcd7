"""``/api/fleet``: every suspension at a glance (the fleet page's data)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query

from ..schemas import errors
from ..schemas_fleet import FleetMember, FleetResponse
from ..services.fleet import DEFAULT_STALE_AFTER_S, fleet_member, fleet_members
from ._deps import HubDep

router = APIRouter(prefix="/api", tags=["fleet"])

StaleAfter = Annotated[
    float,
    Query(
        gt=0,
        le=7 * 86400,
        description="Data older than this, s, makes a member stale (default 5 min).",
    ),
]


@router.get(
    "/fleet",
    summary="Every suspension: modes, alarms, observer health, data age",
    responses=errors(422),
)
async def fleet(hub: HubDep, stale_after_s: StaleAfter = DEFAULT_STALE_AFTER_S) -> FleetResponse:
    """One entry per suspension known by a model, a recording or a running session."""
    members = fleet_members(
        sessions=hub.sessions,
        models=hub.models,
        recordings=hub.recordings,
        now_s=hub.clock.now(),
        stale_after_s=stale_after_s,
    )
    return FleetResponse(stale_after_s=stale_after_s, members=members)


@router.get(
    "/fleet/{suspension:path}",
    summary="One suspension's fleet entry",
    responses=errors(404, 422),
)
async def fleet_suspension(
    suspension: Annotated[str, Path(description="e.g. WE")],
    hub: HubDep,
    stale_after_s: StaleAfter = DEFAULT_STALE_AFTER_S,
) -> FleetMember:
    """Return one suspension's entry; a name with path characters is refused with 422."""
    return fleet_member(
        suspension,
        sessions=hub.sessions,
        models=hub.models,
        recordings=hub.recordings,
        now_s=hub.clock.now(),
        stale_after_s=stale_after_s,
    )
