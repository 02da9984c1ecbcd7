"""The one place where errors become HTTP responses ``{"detail": "<sentence>"}``.

observer errors -> 422, recordings errors -> 422, the server's own tree -> its ``status``,
request-validation errors -> 422 (400 for a body that is not JSON). Anything else is a bug
and answers 500 with a sentence, never a traceback.
"""

from __future__ import annotations

import logging
import re
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import compile_path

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


def _allowed(request: Request) -> set[str]:
    """Return the methods the OpenAPI document gives the request's path (``Allow``).

    Starlette's 405 names one route's methods, and the frontend's mount at ``/`` answers
    what no route takes (404 for ``GET /api/identifications``, 405 ``GET, HEAD`` for
    ``PUT /api/health``); but a path such as ``/api/models/{id}`` is served by several
    routes, one per method, and RFC 9110 (15.5.6) wants them all.
    """
    app = request.app
    table: list[tuple[re.Pattern[str], set[str]]] | None = getattr(app.state, "allow", None)
    if table is None:
        table = [
            (compile_path(path)[0], {m.upper() for m in ops})
            for path, ops in app.openapi()["paths"].items()
        ]
        app.state.allow = table
    methods: set[str] = set()
    for regex, ops in table:
        if regex.match(request.url.path):
            methods |= ops
    return methods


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

    async def http(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, StarletteHTTPException)
        detail: Any = exc.detail
        headers = dict(exc.headers or {})
        status = exc.status_code
        allowed = _allowed(request) if status in (404, 405) else set()
        if allowed and request.method not in allowed:
            # an API path asked with a method it does not take
            status, detail = 405, f"{request.url.path} takes {', '.join(sorted(allowed))}"
            headers["Allow"] = ", ".join(sorted(allowed))
        return JSONResponse({"detail": str(detail)}, status_code=status, headers=headers)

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
