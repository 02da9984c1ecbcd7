"""The fleet: every suspension the server knows, as one overview entry each.

A suspension is known by its stored models, its recordings and its running sessions (a
replay's suspension is its recording's, a live one's the ingest socket's name). Its
*primary session* is the one a control room watches: the live session when there is one,
else the replay with the freshest data. The entry's modes, alarms and observer health are
that session's; its data age counts wall-clock seconds since the session last took a
sample (received for live, processed for a replay), so a member whose data stopped an
hour ago reads 3600 s and is *stale* past ``stale_after_s``.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from typing import Any

from ..messages import AlarmInfo, ModeSample
from ..schemas_fleet import (
    FleetAlarmCounts,
    FleetMember,
    FleetMode,
    FleetModel,
    FleetObserver,
    FleetSession,
)
from .errors import InvalidInputError, NotFoundError
from .models import ModelStore
from .recordings import RecordingStore
from .session_manager import SessionManager
from .sessions import Session

__all__ = [
    "DEFAULT_STALE_AFTER_S",
    "DRIFT_SIGMA",
    "check_suspension_name",
    "fleet_member",
    "fleet_members",
]

#: data older than this (s) makes a member stale unless the request says otherwise
DEFAULT_STALE_AFTER_S = 300.0
#: a tracked mode this many standard uncertainties off its reference is drifting
DRIFT_SIGMA = 2.0

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,31}")
_ACTIVE = ("firing_unacknowledged", "firing_acknowledged", "cleared_unacknowledged")


def check_suspension_name(name: str) -> str:
    r"""Return ``name`` if it can name a suspension; InvalidInputError (422) says why not.

    A name is 1 to 32 letters, digits, ``-`` or ``_``, starting with a letter or digit:
    it becomes part of session ids, URLs and file names, so ``/``, ``\``, ``.`` and the
    like are refused rather than escaped.
    """
    if _NAME.fullmatch(name) is None:
        shown = name if len(name) <= 40 else name[:40] + "..."
        raise InvalidInputError(
            f"{shown!r} is not a suspension name: use 1 to 32 letters, digits, - or _ "
            "(starting with a letter or digit), e.g. WE; no path characters such as / \\ ."
        )
    return name


def _session_suspension(sess: Session, recordings: RecordingStore) -> str:
    name = sess.info.get("suspension") or sess.worker.cfg.extra.get("suspension")
    if not name and sess.recording is not None:
        try:
            name = recordings.get(sess.recording).get("suspension")
        except NotFoundError:
            name = None
    return str(name or "")


def _data_age(sess: Session, now_s: float) -> float | None:
    last = sess.last_data_s
    return None if last is None else max(0.0, now_s - last)


def _primary(sessions: list[tuple[Session, float | None]]) -> Session | None:
    """Pick the live session, else the running replay with the freshest data."""
    running = [(s, a) for s, a in sessions if s.state.value not in ("failed",)]
    if not running:
        return None
    return min(
        running,
        key=lambda sa: (sa[0].kind != "live", math.inf if sa[1] is None else sa[1], sa[0].id),
    )[0]


def _mode_state(m: ModeSample, firing: dict[int, str], pending: set[int]) -> str:
    if m.index in firing:
        return "alarmed"
    if m.tracking_state != "tracked":
        return m.tracking_state
    drift = m.drift_sigma
    if m.index in pending or (drift is not None and abs(drift) > DRIFT_SIGMA):
        return "drifting"
    return "tracked"


def _modes(sess: Session, alarms: list[AlarmInfo]) -> list[FleetMode]:
    out: list[FleetMode] = []
    for mid, msg in sess.dispatch.latest_modes.items():
        firing: dict[int, str] = {}
        pending: set[int] = set()
        for a in alarms:
            if a.model != mid or a.mode is None:
                continue
            if a.isa_state in ("firing_unacknowledged", "firing_acknowledged"):
                if a.severity == "MAJOR" or a.mode not in firing:
                    firing[a.mode] = a.severity
            elif a.isa_state == "pending":
                pending.add(a.mode)
        out.extend(
            FleetMode(
                model=mid,
                index=m.index,
                frequency_hz=m.reference_frequency_hz if m.frequency_hz is None else m.frequency_hz,
                state=_mode_state(m, firing, pending),
                severity=firing.get(m.index, "NO_ALARM"),
            )
            for m in msg.modes
        )
    return out


def _alarm_counts(alarms: list[AlarmInfo]) -> FleetAlarmCounts:
    firing = Counter(
        a.severity
        for a in alarms
        if a.isa_state in ("firing_unacknowledged", "firing_acknowledged")
    )
    unacked = sum(1 for a in alarms if a.isa_state in _ACTIVE and not a.acknowledged)
    return FleetAlarmCounts(
        MAJOR=firing["MAJOR"],
        MINOR=firing["MINOR"],
        INVALID=firing["INVALID"],
        unacknowledged=unacked,
    )


def _observers(sess: Session) -> list[FleetObserver]:
    return [
        FleetObserver(model=mid, ok=h.ok, nis=h.nis, nis_expected=h.nis_expected)
        for mid, h in sess.dispatch.latest_health.items()
    ]


def _status(
    primary: Session | None,
    age: float | None,
    counts: FleetAlarmCounts,
    modes: list[FleetMode],
    stale_after_s: float,
) -> tuple[str, str]:
    if primary is None:
        return "no_data", "no running session"
    if age is None:
        return "no_data", "waiting for the first sample"
    if age > stale_after_s:
        return "stale", f"stale: no data for {_words(age)} (more than {_words(stale_after_s)})"
    n_alarm = counts.MAJOR + counts.MINOR + counts.INVALID
    if n_alarm:
        return "alarm", f"{n_alarm} alarm{'s' if n_alarm > 1 else ''} firing"
    drifting = sum(1 for m in modes if m.state == "drifting")
    if drifting:
        return "drifting", f"{drifting} mode{'s' if drifting > 1 else ''} drifting"
    return "ok", "all tracked modes within their limits"


def _words(seconds: float) -> str:
    """Say a duration as an operator does: 45 s, 12 min, 1 h 05 min, 3 d."""
    s = max(0.0, seconds)
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    if s < 172800:
        h, m = divmod(round(s / 60), 60)
        return f"{h} h {m:02d} min"
    return f"{s / 86400:.0f} d"


def _member(
    name: str,
    sessions: list[Session],
    models: list[dict[str, Any]],
    n_recordings: int,
    now_s: float,
    stale_after_s: float,
) -> FleetMember:
    aged = [(s, _data_age(s, now_s)) for s in sessions]
    primary = _primary(aged)
    age = None if primary is None else _data_age(primary, now_s)
    alarms = [] if primary is None else primary.alarms.list()
    modes = [] if primary is None else _modes(primary, alarms)
    observers = [] if primary is None else _observers(primary)
    counts = _alarm_counts(alarms)
    stale = primary is not None and age is not None and age > stale_after_s
    status, text = _status(primary, age, counts, modes, stale_after_s)
    health = "unknown" if not observers else ("ok" if all(o.ok for o in observers) else "poor")
    return FleetMember(
        suspension=name,
        status=status,
        status_text=text,
        primary_session=None if primary is None else primary.id,
        sessions=[
            FleetSession(
                id=s.id,
                kind=s.kind,
                state=s.state.value,
                recording=s.recording,
                position_s=s.position_s,
                data_age_s=a,
            )
            for s, a in aged
        ],
        models=[
            FleetModel(
                id=str(m["id"]),
                name=str(m.get("name") or ""),
                order=m.get("order"),
                sensors=", ".join(str(x) for x in m.get("outputs", [])),
            )
            for m in models
        ],
        recordings=n_recordings,
        modes=modes,
        mode_counts=dict(Counter(m.state for m in modes)),
        alarms=counts,
        observer_health=health,
        observers=observers,
        data_age_s=age,
        stale=stale,
    )


def fleet_members(
    *,
    sessions: SessionManager,
    models: ModelStore,
    recordings: RecordingStore,
    now_s: float,
    stale_after_s: float = DEFAULT_STALE_AFTER_S,
) -> list[FleetMember]:
    """Return one entry per known suspension, sorted by name.

    Parameters
    ----------
    sessions, models, recordings
        The server's stores.
    now_s : float
        The server clock's time (the clock the sessions stamp their samples with).
    stale_after_s : float
        Data older than this, s, is stale.
    """
    if not (math.isfinite(stale_after_s) and stale_after_s > 0):
        raise InvalidInputError(f"stale_after_s must be a positive number, not {stale_after_s}")
    by_name: dict[str, list[Session]] = {}
    for sess in list(sessions.sessions.values()):
        by_name.setdefault(_session_suspension(sess, recordings), []).append(sess)
    model_list = models.list()
    rec_count = Counter(str(r.get("suspension") or "") for r in recordings.list())
    names = set(by_name) | set(rec_count) | {str(m.get("suspension") or "") for m in model_list}
    names.discard("")
    return [
        _member(
            n,
            by_name.get(n, []),
            [m for m in model_list if m.get("suspension") == n],
            rec_count.get(n, 0),
            now_s,
            stale_after_s,
        )
        for n in sorted(names)
    ]


def fleet_member(
    name: str,
    *,
    sessions: SessionManager,
    models: ModelStore,
    recordings: RecordingStore,
    now_s: float,
    stale_after_s: float = DEFAULT_STALE_AFTER_S,
) -> FleetMember:
    """Return the entry of suspension ``name`` (422 for a bad name, 404 for an unknown one)."""
    check_suspension_name(name)
    for m in fleet_members(
        sessions=sessions,
        models=models,
        recordings=recordings,
        now_s=now_s,
        stale_after_s=stale_after_s,
    ):
        if m.suspension == name:
            return m
    raise NotFoundError(f"no suspension {name!r}: no model, recording or session names it")
