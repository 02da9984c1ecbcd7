"""The FastAPI application factory."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from fastapi.responses import FileResponse, HTMLResponse
from fastapi.staticfiles import StaticFiles

from .handlers import install_error_handlers
from .routes import (
    compare,
    controller,
    fleet,
    health,
    identifications,
    models,
    recordings,
    references,
    sessions,
    ws,
)
from .routes.alarm_stats import router as alarm_stats_router
from .services.clock import Clock
from .services.hub import Hub
from .settings import Settings

__all__ = ["FRONTEND_DIR", "create_app"]

FRONTEND_DIR = Path(__file__).resolve().parents[1] / "frontend"

_PLACEHOLDER = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>modescope</title></head>
<body><h1>modescope</h1>
<p>The dashboard is not installed in this build. The HTTP API is described at
<a href="/docs">/docs</a> (OpenAPI at <a href="/openapi.json">/openapi.json</a>).</p>
</body></html>
"""

API_DESCRIPTION = """Mode monitoring of seismic isolation suspensions: model and recording
stores, identification jobs, replayed and live sessions running modal Kalman observers,
mode tracking and drift alarms. Websockets: `WS /ws/sessions/{id}` (messages of
`server.messages`, version 1) and `WS /ws/ingest/{suspension}`. Errors are
`{"detail": "<sentence>"}`. With `MODESCOPE_TOKEN` set, POST, DELETE and ingest need
`Authorization: Bearer <token>`."""


def create_app(settings: Settings | None = None, *, clock: Clock | None = None) -> FastAPI:
    """Build the application.

    Parameters
    ----------
    settings : Settings, optional
        Defaults to ``Settings()`` (the environment), read here, not at import time.
    clock : Clock, optional
        Time source of replays and alarms; tests pass a ``FakeClock``.
    """
    settings = settings or Settings()
    hub = Hub(settings, clock=clock)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        await hub.start()
        try:
            yield
        finally:
            await hub.stop()

    app = FastAPI(
        title="modescope",
        version="1",
        description=API_DESCRIPTION,
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.hub = hub
    install_error_handlers(app)
    for mod in (
        health,
        models,
        compare,
        controller,
        recordings,
        references,
        identifications,
        sessions,
        ws,
        fleet,
    ):
        app.include_router(mod.router)
    app.include_router(alarm_stats_router)
    _mount_frontend(app)
    _document_limits(app, settings)
    return app


def _document_limits(app: FastAPI, settings: Settings) -> None:
    """Write this server's configured limits into its OpenAPI document.

    The identification service refuses an ``order`` above ``max_model_order`` (a setting,
    so not in the pydantic model); the document says so, so it stays the API.
    """
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is not None:
            return app.openapi_schema
        schema = build()  # FastAPI keeps this very dict as app.openapi_schema
        order = schema["components"]["schemas"]["IdentificationRequest"]["properties"]["order"]
        for branch in order["anyOf"]:
            if branch.get("type") == "integer":
                branch["maximum"] = settings.max_model_order
        return schema

    app.openapi = openapi  # type: ignore[method-assign]


def _mount_frontend(app: FastAPI) -> None:
    # Plotly.js from the installed plotly package: the dashboard must work with no internet.
    import plotly

    plotly_js = Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"

    @app.get("/static/plotly.min.js", include_in_schema=False)
    async def plotly_min_js() -> FileResponse:
        return FileResponse(plotly_js, media_type="text/javascript")

    if (FRONTEND_DIR / "index.html").is_file():
        app.mount("/", StaticFiles(directory=FRONTEND_DIR, html=True), name="frontend")
        return

    @app.get("/", include_in_schema=False)
    async def placeholder() -> HTMLResponse:
        return HTMLResponse(_PLACEHOLDER)
