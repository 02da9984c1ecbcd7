"""A session's states and the table of the actions that move between them.

A replay: ``starting`` -> ``playing`` <-> ``paused`` -> ``finished`` (or ``failed``), with
seek in any state but ``failed`` (a finished replay sought back is paused there), and
restart (from zero, playing, a new pass of the alarms) from any state a replay plays
from or is paused or finished in. A live
session is ``live`` until it fails. Every change is one lookup in :data:`TRANSITIONS`;
an action absent for the current state is refused (409).
"""

from __future__ import annotations

from enum import StrEnum

from .errors import ConflictError

__all__ = ["TRANSITIONS", "Action", "SessionState", "next_state"]


class SessionState(StrEnum):
    """Where a session is (the ``state`` of ``GET /api/sessions/{id}``)."""

    STARTING = "starting"
    PLAYING = "playing"
    PAUSED = "paused"
    FINISHED = "finished"
    FAILED = "failed"
    LIVE = "live"


class Action(StrEnum):
    """What moves a session: the operator's play, pause, seek and restart, or the driver's."""

    PLAY = "play"
    PAUSE = "pause"
    SEEK = "seek"
    RESTART = "restart"
    END = "end"
    FAIL = "fail"


_S, _A = SessionState, Action

#: (state, action) -> new state; an action absent here is refused with 409.
TRANSITIONS: dict[tuple[SessionState, Action], SessionState] = {
    (_S.STARTING, _A.PLAY): _S.PLAYING,
    (_S.STARTING, _A.PAUSE): _S.PAUSED,
    (_S.PLAYING, _A.PLAY): _S.PLAYING,
    (_S.PLAYING, _A.PAUSE): _S.PAUSED,
    (_S.PAUSED, _A.PLAY): _S.PLAYING,
    (_S.PAUSED, _A.PAUSE): _S.PAUSED,
    (_S.FINISHED, _A.PLAY): _S.PLAYING,
    (_S.FINISHED, _A.PAUSE): _S.FINISHED,
    (_S.STARTING, _A.SEEK): _S.STARTING,
    (_S.PLAYING, _A.SEEK): _S.PLAYING,
    (_S.PAUSED, _A.SEEK): _S.PAUSED,
    (_S.FINISHED, _A.SEEK): _S.PAUSED,
    (_S.PLAYING, _A.RESTART): _S.PLAYING,
    (_S.PAUSED, _A.RESTART): _S.PLAYING,
    (_S.FINISHED, _A.RESTART): _S.PLAYING,
    (_S.PLAYING, _A.END): _S.FINISHED,
    # a broken recording, model or driver fails the session from wherever it was
    (_S.STARTING, _A.FAIL): _S.FAILED,
    (_S.PLAYING, _A.FAIL): _S.FAILED,
    (_S.PAUSED, _A.FAIL): _S.FAILED,
    (_S.FINISHED, _A.FAIL): _S.FAILED,
    (_S.LIVE, _A.FAIL): _S.FAILED,
    (_S.FAILED, _A.FAIL): _S.FAILED,
}


def next_state(state: SessionState, action: Action) -> SessionState:
    """Return the state ``action`` leads to from ``state``; ConflictError when refused."""
    new = TRANSITIONS.get((state, action))
    if new is None:
        raise ConflictError(f"cannot {action} a session that is {state}")
    return new
