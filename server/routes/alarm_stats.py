"""``GET /api/sessions/{id}/alarm-stats``: how the session's alarm system performs."""

from __future__ import annotations

import math

from fastapi import APIRouter

from ..schemas import errors
from ..schemas_alarms import AlarmStats, BadActor
from ..services.alarms import alarm_stats
from ._deps import HubDep

router = APIRouter(prefix="/api/sessions", tags=["sessions"])


@router.get(
    "/{session_id}/alarm-stats",
    summary="Alarm rates, chattering and stale alarms, bad actors",
    responses=errors(404, 422),
)
async def get_alarm_stats(session_id: str, hub: HubDep) -> AlarmStats:
    """Alarms per 10 min (mean and peak) and per hour, chattering and stale alarms, bad actors.

    A running session counts the session time it has seen data for; a stopped one (its
    alarms persisted) up to the latest time its alarms mention.
    """
    if session_id in hub.sessions.sessions:
        sess = hub.sessions.get(session_id)
        eng = sess.alarms
        s = alarm_stats(eng.list(), eng.observed(), position_s=sess.position_s)
    else:
        s = alarm_stats(hub.alarm_list(session_id), {}, position_s=math.nan)
    return AlarmStats(
        session=session_id,
        observed_s=s.observed_s,
        alarms=s.alarms,
        per_hour=s.per_hour,
        per_10min_mean=s.per_10min_mean,
        per_10min_peak=s.per_10min_peak,
        episodes=s.episodes,
        chattering=s.chattering,
        stale=s.stale,
        bad_actors=[BadActor(**vars(b)) for b in s.bad_actors],
    )
