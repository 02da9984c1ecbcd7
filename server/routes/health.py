"""``GET /api/health``: liveness, demo progress."""

from __future__ import annotations

from fastapi import APIRouter

from ..schemas import Health
from ._deps import HubDep

router = APIRouter(prefix="/api", tags=["health"])


@router.get("/health", summary="Liveness and demo progress")
async def health(hub: HubDep) -> Health:
    """Answer at once, even while the demo is being generated."""
    return Health(**hub.health(), max_upload_bytes=hub.settings.max_upload_bytes)
