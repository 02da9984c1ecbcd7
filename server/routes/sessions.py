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
from ..services.alarms.query import AlarmQuery, query_alarms
from ..services.errors import NotFoundError
from ..services.hub import Hub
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


#: The most alarms one page of ``GET /api/sessions/{id}/alarms`` holds.
MAX_ALARM_PAGE = 1000
AlarmStateName = Literal[
    "pending",
    "firing",
    "resolved",
    "firing_unacknowledged",
    "firing_acknowledged",
    "cleared_unacknowledged",
    "shelved",
    "suppressed",
    "normal",
]
AlarmKind = Literal["frequency", "damping", "observer_health", "no_data", "sensor_disagreement"]
Severity = Literal["NO_ALARM", "MINOR", "MAJOR", "INVALID"]


@router.get(
    "/{session_id}/alarms",
    summary="Alarms so far, filtered and paged",
    responses={
        **errors(404, 422),
        200: {
            "description": "One page; the header X-Total-Count gives how many match.",
            "headers": {"X-Total-Count": {"schema": {"type": "integer"}}},
        },
    },
)
async def list_alarms(
    session_id: str,
    hub: HubDep,
    response: Response,
    model: list[str] | None = Query(None, description="Only these models' alarms."),  # noqa: B008
    mode: list[int] | None = Query(None, description="Only these modes' alarms."),  # noqa: B008
    kind: list[AlarmKind] | None = Query(None, description="Only these kinds."),  # noqa: B008
    severity: list[Severity] | None = Query(None, description="Only these severities."),  # noqa: B008
    state: list[AlarmStateName] | None = Query(  # noqa: B008
        None,
        description="Only alarms in these states: lifecycle states (pending, firing, "
        "resolved) or ISA-18.2 states (firing_unacknowledged, firing_acknowledged, "
        "cleared_unacknowledged, shelved, suppressed, normal).",
    ),
    order: Literal["oldest", "newest"] = Query(
        "oldest", description="oldest: in the order raised; newest: latest pass and time first."
    ),
    offset: int = Query(0, ge=0, description="Skip this many matching alarms."),
    limit: int = Query(
        500, ge=1, le=MAX_ALARM_PAGE, description=f"At most this many (1-{MAX_ALARM_PAGE})."
    ),
) -> list[AlarmInfo]:
    """Return the session's alarms that pass every filter given (persisted across restarts).

    Repeat a parameter to accept several values (``state=shelved&state=suppressed``). Each
    alarm carries its ISA-18.2 state (``isa_state``), computed when it is sent.
    """
    q = AlarmQuery(
        model=frozenset(model or ()),
        mode=frozenset(mode or ()),
        kind=frozenset(kind or ()),
        severity=frozenset(severity or ()),
        state=frozenset(state or ()),
        order=order,
        offset=offset,
        limit=limit,
    )
    page, total = query_alarms(hub.alarm_list(session_id), q)
    response.headers["X-Total-Count"] = str(total)
    return page


def _alarm(hub: Hub, session_id: str, alarm_id: str) -> AlarmInfo:
    """One alarm as the list shows it (with its suppression); NotFoundError when unknown."""
    for a in hub.alarm_list(session_id):
        if a.id == alarm_id:
            return a
    raise NotFoundError(f"session {session_id} has no alarm {alarm_id!r}")


@router.get("/{session_id}/alarms/{alarm_id}", summary="One alarm", responses=errors(404, 422))
async def get_alarm(session_id: str, alarm_id: str, hub: HubDep) -> AlarmInfo:
    """Return the alarm with its acknowledgement (author, reason, time) and shelve."""
    return _alarm(hub, session_id, alarm_id)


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
    """Mark the alarm acknowledged; ``author`` and ``reason`` are stored with the time."""
    sess = hub.sessions.get(session_id)
    body = body or AckRequest()
    sess.alarms.acknowledge(alarm_id, author=body.author, reason=body.reason)
    a = _alarm(hub, session_id, alarm_id)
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
    """Shelve the alarm for ``duration_s`` of wall-clock time, with author and reason.

    For a replay the answer also says the session time the shelve ends at, at the current
    speed (``shelved_until_replay_s``; null past the recording's end).
    """
    sess = hub.sessions.get(session_id)
    replay = (sess.position_s, sess.speed, sess.duration_s) if sess.kind == "replay" else None
    sess.alarms.shelve(
        alarm_id,
        author=body.author,
        reason=body.reason,
        duration_s=body.duration_s,
        replay=replay,
    )
    a = _alarm(hub, session_id, alarm_id)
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
