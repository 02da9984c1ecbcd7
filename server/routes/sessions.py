"""``/api/sessions``: start a replay, state, control, stop, alarms, trends."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Body, Depends, Query, Response
from pydantic import StringConstraints

from ..auth import require_token
from ..messages import AlarmInfo
from ..schemas import (
    AckRequest,
    ControlRequest,
    SessionRequest,
    SessionState,
    ShelveRequest,
    Trends,
    errors,
)
from ..services.translate import trend_points
from ._deps import HubDep

router = APIRouter(prefix="/api/sessions", tags=["sessions"])

#: A trend series name as the session's trend store writes it (server.services.sessions).
SeriesName = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_-]+/([0-9]+/)?[a-z_]+$")]


@router.post(
    "",
    status_code=201,
    summary="Start a replay",
    dependencies=[Depends(require_token)],
    responses=errors(400, 401, 404, 409, 422),
)
async def create_session(body: SessionRequest, hub: HubDep) -> SessionState:
    """Replay ``recording`` through ``models`` at ``speed`` (1 = real time, 0 = fastest)."""
    sess = await hub.sessions.create_replay(
        body.recording, body.models, speed=body.speed, loop=body.loop, start_s=body.start_s
    )
    return SessionState(**sess.state_dict())


@router.get("", summary="List sessions")
async def list_sessions(hub: HubDep) -> list[SessionState]:
    """Every running session (replays and live ones)."""
    return [SessionState(**s.state_dict()) for s in hub.sessions.sessions.values()]


@router.get("/{session_id}", summary="Session state", responses=errors(404, 422))
async def get_session(session_id: str, hub: HubDep) -> SessionState:
    """Return the state, position, duration and speed of a session."""
    return SessionState(**hub.sessions.get(session_id).state_dict())


@router.post(
    "/{session_id}/control",
    summary="Play, pause, seek, restart from zero or change speed",
    dependencies=[Depends(require_token)],
    responses=errors(400, 401, 404, 409, 422),
)
async def control_session(session_id: str, body: ControlRequest, hub: HubDep) -> SessionState:
    """Apply one action of the replay state machine."""
    sess = hub.sessions.get(session_id)
    state = await sess.control(body.action, position_s=body.position_s, speed=body.speed)
    return SessionState(**state)


@router.delete(
    "/{session_id}",
    status_code=204,
    summary="Stop a session",
    dependencies=[Depends(require_token)],
    responses=errors(401, 404, 422),
)
async def delete_session(session_id: str, hub: HubDep) -> Response:
    """Stop the session and its worker."""
    await hub.sessions.delete(session_id)
    return Response(status_code=204)


@router.get("/{session_id}/alarms", summary="All alarms so far", responses=errors(404, 422))
async def list_alarms(session_id: str, hub: HubDep) -> list[AlarmInfo]:
    """Every alarm of the session, oldest first (persisted across restarts)."""
    return hub.alarm_list(session_id)


@router.post(
    "/{session_id}/alarms/{alarm_id}/ack",
    summary="Acknowledge an alarm",
    dependencies=[Depends(require_token)],
    responses=errors(400, 401, 404, 422),
)
async def ack_alarm(
    session_id: str,
    alarm_id: str,
    hub: HubDep,
    body: AckRequest | None = Body(None),  # noqa: B008
) -> AlarmInfo:
    """Mark the alarm acknowledged (``author`` optional)."""
    sess = hub.sessions.get(session_id)
    a = sess.alarms.acknowledge(alarm_id, author=(body.author if body else "operator"))
    sess.publish_alarm(a)
    return a


@router.post(
    "/{session_id}/alarms/{alarm_id}/shelve",
    summary="Shelve an alarm",
    dependencies=[Depends(require_token)],
    responses=errors(400, 401, 404, 422),
)
async def shelve_alarm(
    session_id: str, alarm_id: str, body: ShelveRequest, hub: HubDep
) -> AlarmInfo:
    """Shelve the alarm for ``duration_s`` of session time, with author and reason."""
    sess = hub.sessions.get(session_id)
    a = sess.alarms.shelve(
        alarm_id, author=body.author, reason=body.reason, until_s=sess.position_s + body.duration_s
    )
    sess.publish_alarm(a)
    return a


@router.get("/{session_id}/trends", summary="Trend history", responses=errors(404, 422))
async def get_trends(
    session_id: str,
    hub: HubDep,
    resolution: Literal["1s", "1m"] = "1m",
    series: list[SeriesName] | None = Query(  # noqa: B008
        None,
        description="Only these series: <model>/<mode>/amplitude, <model>/<mode>/frequency_hz, "
        "<model>/<mode>/damping_ratio or <model>/nis (default: every series).",
    ),
    max_points: int = Query(3600, ge=1, le=100_000),
) -> Trends:
    """Min/mean/max per bin of every series (``<model>/<mode>/frequency_hz``, ...)."""
    sess = hub.sessions.get(session_id)
    hist = sess.trends.history(resolution, names=series, max_points=max_points)
    return Trends(
        session=session_id,
        resolution=resolution,
        series={k: trend_points(v) for k, v in hist.items()},
    )
