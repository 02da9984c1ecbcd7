"""``GET /api/health``: liveness, demo progress."""

from __future__ import annotations

from fastapi import APIRouter, Request

from ..schemas import Health
from ..services.hub import Hub

router = APIRouter(prefix="/api", tags=["health"])


@router.get("/health", summary="Liveness and demo progress")
async def health(request: Request) -> Health:
    """Answer at once, even while the demo is being generated."""
    hub: Hub = request.app.state.hub
    return Health(**hub.health())
