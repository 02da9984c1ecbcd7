"""The dependencies that routes declare (FastAPI ``Depends``) instead of reaching into app state."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends
from starlette.requests import HTTPConnection

from ..services.hub import Hub


def get_hub(conn: HTTPConnection) -> Hub:
    """Return the application's one :class:`Hub`, for HTTP routes and websockets alike."""
    hub: Hub = conn.app.state.hub
    return hub


#: Annotate a route parameter ``hub: HubDep`` to receive the hub.
HubDep = Annotated[Hub, Depends(get_hub)]
