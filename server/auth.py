"""Access control (CONTRACT section 5): a bearer token guards every state change."""

from __future__ import annotations

import hmac

from fastapi import Request

from .services.errors import UnauthorizedError
from .settings import Settings

__all__ = ["check_token", "require_token"]


def check_token(settings: Settings, authorization: str | None) -> None:
    """Raise UnauthorizedError unless ``authorization`` carries the configured token."""
    if not settings.token:
        return
    expected = f"Bearer {settings.token}"
    if authorization is None or not hmac.compare_digest(authorization.encode(), expected.encode()):
        raise UnauthorizedError(
            "this server needs 'Authorization: Bearer <token>' (MODESCOPE_TOKEN) for changes"
        )


async def require_token(request: Request) -> None:
    """FastAPI dependency for POST and DELETE routes."""
    settings: Settings = request.app.state.settings
    check_token(settings, request.headers.get("authorization"))
