"""The one place where errors become HTTP responses ``{"detail": "<sentence>"}``.

observer errors -> 422, recordings errors -> 422, the server's own tree -> its ``status``,
request-validation errors -> 422 (400 for a body that is not JSON). Anything else is a bug
and answers 500 with a sentence, never a traceback.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

import observer
import recordings

from .services.errors import ServiceError

__all__ = ["install_error_handlers", "status_for"]

log = logging.getLogger("modescope.server")


def status_for(exc: BaseException) -> int:
    """HTTP status code for an exception raised by a service or the numerics."""
    if isinstance(exc, ServiceError):
        return exc.status
    if isinstance(exc, observer.ObserverError):
        return 422
    if isinstance(exc, recordings.RecordingError):
        return 422
    return 500


def _sentence(exc: RequestValidationError) -> tuple[int, str]:
    parts = []
    status = 422
    for err in exc.errors():
        loc = ".".join(str(x) for x in err.get("loc", ()) if x != "body")
        if err.get("type") == "json_invalid":
            status = 400
            ctx = err.get("ctx") or {}
            return status, f"the request body is not valid JSON: {ctx.get('error', 'parse error')}"
        msg = str(err.get("msg", "invalid"))
        parts.append(f"{loc}: {msg}" if loc else msg)
    return status, "invalid request: " + "; ".join(parts)


def install_error_handlers(app: FastAPI) -> None:
    """Register the handlers on ``app``."""

    async def known(_: Request, exc: Exception) -> JSONResponse:
        status = status_for(exc)
        headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
        return JSONResponse({"detail": str(exc)}, status_code=status, headers=headers)

    async def validation(_: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, RequestValidationError)
        status, text = _sentence(exc)
        return JSONResponse({"detail": text}, status_code=status)

    async def http(_: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, StarletteHTTPException)
        detail: Any = exc.detail
        return JSONResponse({"detail": str(detail)}, status_code=exc.status_code)

    async def unexpected(_: Request, exc: Exception) -> JSONResponse:
        status = status_for(exc)
        if status == 500:
            log.exception("unexpected error", exc_info=exc)
            return JSONResponse(
                {"detail": f"internal error ({type(exc).__name__}); see the server log"},
                status_code=500,
            )
        return JSONResponse({"detail": str(exc)}, status_code=status)

    app.add_exception_handler(ServiceError, known)
    app.add_exception_handler(observer.ObserverError, known)
    app.add_exception_handler(recordings.RecordingError, known)
    app.add_exception_handler(RequestValidationError, validation)
    app.add_exception_handler(StarletteHTTPException, http)
    app.add_exception_handler(Exception, unexpected)
