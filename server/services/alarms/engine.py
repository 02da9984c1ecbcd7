"""Drift alarms of one session: detectors per (model, mode, kind), one lifecycle, SQLite.

Severity (EPICS): MINOR above the set threshold, MAJOR above ``major_sigma``, INVALID for
no data or a broken observer (NIS non-finite or far off). The detectors are in
:mod:`.detectors` and :mod:`.glr`, the lifecycle in :mod:`.lifecycle`, the table in
:mod:`.store`.

Only modes the tracker locks on alarm (:mod:`.gate`, judged against the mode as operated:
a closed damping loop's damping is not a failure to lock); the rest are tracked and
published but never alarm.

False-alarm rate: the frequency CUSUM is calibrated for 1 per trackable mode per 30 days
(``Thresholds.false_alarms_per_day``, from Siegmund's run length), assuming the reference
median is the true mean; at the IP's bound with a 900 s reference it raises about 6 per 30
days (``bench/detection_glr.py --sessions 20``). The GLR (``frequency_statistic="glr"``,
:mod:`.glr`) is calibrated with its baseline's error included, by simulation.
A readout fault (:mod:`.sensors`) is an INVALID observer-health alarm of the session, and
no estimate whose window holds it is judged.
"""

from __future__ import annotations

import builtins
import dataclasses
import math
import uuid
from collections.abc import Sequence
from datetime import UTC, datetime, timedelta
from typing import Any, Literal

from ...messages import AlarmInfo
from ..errors import NotFoundError
from .detectors import FrequencyCusum, MedianDrift, ModeDetector, TrackedValue
from .gate import trackable, tracking_status
from .glr import FrequencyGlr
from .health import HealthDetector, NoDataDetector
from .lifecycle import AlarmKey, Reading, Slot, step
from .query import with_suppression
from .sensors import SensorDetector
from .store import AlarmDB, utc_now
from .thresholds import Thresholds

__all__ = ["AlarmEngine"]


def _new_id() -> str:
    return uuid.uuid4().hex[:12]


class AlarmEngine:
    """The alarms of one session."""

    def __init__(self, db: AlarmDB, session: str, thresholds: Thresholds | None = None) -> None:
        self.db = db
        self.session = session
        self.th = thresholds or Thresholds()
        self._modes: dict[AlarmKey, FrequencyCusum | MedianDrift] = {}
        self._health: dict[str, HealthDetector] = {}
        self._no_data = NoDataDetector(self.th)
        self._sensors = SensorDetector()
        self._slots: dict[AlarmKey, Slot] = {}
        self._start_s: float | None = None
        self.alarms: dict[str, AlarmInfo] = {a.id: a for a in db.load(session)}
        for a in self.alarms.values():
            if a.state != "resolved":
                latched = a.chattering and a.state == "firing"
                self._slots[AlarmKey(a.model, a.mode, a.kind)] = Slot(a, latched=latched)
        # a session with history (the demo after a restart) goes on with a new pass
        self.pass_number = 1 + max((a.pass_number for a in self.alarms.values()), default=0)
        self._pass_has_data = False
        # session time each pass has covered: first and last block seen (alarm-stats rates)
        self._spans: dict[int, tuple[float, float]] = {}

    def observed(self) -> dict[int, float]:
        """Return the session time (s) this engine has seen data for, per pass number."""
        return {p: hi - lo for p, (lo, hi) in self._spans.items()}

    def new_pass(self, t_s: float, reason: str) -> list[AlarmInfo]:
        """Start the session's data again (a replay looped or restarted from its start).

        Session time goes back, so the open alarms of the previous pass are resolved (their
        message says why; history is kept) and every mode is calibrated again from the new
        pass's reference period. Returns the alarms that changed. The alarms of the new pass
        carry the next :attr:`pass_number` (a pass that saw no data keeps its number).
        """
        changed = []
        now = utc_now()
        for a in list(self.alarms.values()):
            if a.state == "resolved":
                continue
            a = a.model_copy(
                update={
                    "state": "resolved",
                    "since_s": t_s,
                    "since_utc": now,
                    "message": f"{a.message} ({reason})",
                }
            )
            self.alarms[a.id] = a
            self.db.save(self.session, a)
            changed.append(a)
        self._modes, self._health, self._slots = {}, {}, {}
        self._sensors = SensorDetector()
        self._start_s = None
        if self._pass_has_data:
            self.pass_number += 1
            self._pass_has_data = False
        return changed

    # ------------------------------------------------------------------ inputs
    def observe_mode(
        self,
        t_s: float,
        model: str,
        mode: int,
        kind: Literal["frequency", "damping"],
        value: float,
        reference: float,
        sigma: float,
        window_s: float = math.nan,
        fit_sigma: float = math.nan,
    ) -> list[AlarmInfo]:
        """Feed one tracked estimate; return the alarms whose state changed.

        ``fit_sigma`` is the fit's own uncertainty when it has one (the input-output
        tracker's); frequency alarms then measure drifts in it (calibrated over the
        reference period), ``sigma`` still decides whether the tracker locks on the mode.

        ``sigma`` is the estimate's physics-limit uncertainty and ``window_s`` the window
        it comes from; the reference spread is rescaled to the current window by
        ``sqrt(T_reference / T)`` (the IP's windows are still growing during the reference
        period, so their early spread overstates what a full window achieves).
        """
        if self._start_s is None:
            self._start_s = t_s
        if self._sensors.contaminated(t_s, window_s):
            return []  # a faulty readout in the window: the estimate says nothing of the mode
        key = AlarmKey(model, mode, kind)
        det: FrequencyCusum | MedianDrift | None = self._modes.get(key)
        if det is None:
            stat = self.th.frequency_statistic if kind == "frequency" else "median"
            if stat == "median":
                det = MedianDrift(self.th, kind=kind)
            else:
                det = FrequencyGlr(self.th) if stat == "glr" else FrequencyCusum(self.th)
            self._modes[key] = det
        det.count(value, reference)
        gate = det.calibration is not None and self.trackable(model, mode)
        label = f"{mode} of model {model}"
        x = TrackedValue(t_s, value, reference, sigma, window_s, fit_sigma)
        if isinstance(det, FrequencyCusum):
            slot = self._slots.get(key)
            firing = slot is not None and slot.alarm is not None and slot.alarm.state == "firing"
            r = det.observe(x, start_s=self._start_s, gate=gate, firing=firing, label=label)
        else:
            r = det.observe(x, start_s=self._start_s, gate=gate, label=label)
        if r is None:
            return []
        out = self._apply(key, self._suppressed(key, r, t_s, window_s), t_s)
        det.settled(self._slots[key].alarm, bool(out))
        return out

    def observe_health(self, t_s: float, model: str, nis_per_output: float) -> list[AlarmInfo]:
        """Feed the mean NIS per output of one block; return changed alarms."""
        if self._start_s is None:
            self._start_s = t_s
        det = self._health.setdefault(model, HealthDetector(self.th))
        r = det.observe(t_s, self._start_s, model, nis_per_output)
        if r is None:
            return []
        key = AlarmKey(model, None, "observer_health")
        return self._apply(key, self._suppressed(key, r, t_s), t_s)

    def _cause(self, key: AlarmKey, t_s: float, window_s: float) -> AlarmInfo | None:
        """Return the active alarm that a reading of ``key`` is a consequence of, if any.

        Designed suppression (ISA-18.2 section 11, EEMUA 191 section 8): a model whose
        mode's frequency or damping has moved no longer fits the plant, so its observer's
        NIS rises with it (the demo's chain step raises it from 1.3 to about 100 times);
        and a mode's damping is fitted too high on every window that straddles a change of
        its frequency (its line broadens: 0.25 against 0.0055 across the demo's step), for
        up to a window plus the running median's span after it, taken as two windows.
        """
        for k, slot in self._slots.items():
            a = slot.alarm
            if a is None or k.model != key.model or k == key:
                continue
            if key.kind == "observer_health" and k.kind in ("frequency", "damping"):
                if a.state != "resolved":
                    return a
            elif key.kind == "damping" and k == AlarmKey(key.model, key.mode, "frequency"):
                recent = a.fired_s is not None and t_s - a.since_s < 2 * window_s
                if a.state != "resolved" or recent:
                    return a
        return None

    def _suppressed(
        self, key: AlarmKey, r: Reading, t_s: float, window_s: float = math.nan
    ) -> Reading:
        """Count a consequential reading as clear, unless its own alarm already fires."""
        slot = self._slots.get(key)
        if slot is not None and slot.alarm is not None and slot.alarm.state == "firing":
            return r
        cause = self._cause(key, t_s, window_s)
        if cause is None:
            return r
        what = f"{cause.kind} alarm of mode {cause.mode}"
        return dataclasses.replace(
            r, score=-math.inf, message=f"{r.message} (suppressed: the {what} is active)"
        )

    def observe_sensors(self, t_s: float, faults: Sequence[tuple[str, str]]) -> list[AlarmInfo]:
        """Feed one block's faulty readouts ``(channel, reason)``; return changed alarms."""
        r = self._sensors.observe(t_s, faults)
        return self._apply(AlarmKey("*", None, "observer_health"), r, t_s)

    def observe_agreement(self, t_s: float, model: str, mode: int, r: Reading) -> list[AlarmInfo]:
        """Feed a sensor-agreement reading (:mod:`..agreement`); return changed alarms."""
        return self._apply(AlarmKey(model, mode, "sensor_disagreement"), r, t_s)

    def observe_data(self, t_s: float, present: bool) -> list[AlarmInfo]:
        """Record whether a block had data; a gap raises an INVALID ``no_data`` alarm."""
        self._pass_has_data = True
        lo, hi = self._spans.get(self.pass_number, (t_s, t_s))
        self._spans[self.pass_number] = (min(lo, t_s), max(hi, t_s))
        return self._apply(AlarmKey("*", None, "no_data"), self._no_data.observe(present), t_s)

    def _apply(self, key: AlarmKey, r: Reading, t_s: float) -> list[AlarmInfo]:
        slot, changed = step(
            self._slots.get(key, Slot()),
            r,
            t_s,
            key=key,
            pass_number=self.pass_number,
            new_id=_new_id,
            now_utc=utc_now,
        )
        self._slots[key] = slot
        if changed is None:
            return []
        self.alarms[changed.id] = changed
        self.db.save(self.session, changed)
        return [changed]

    # ------------------------------------------------------------------ the gate
    def _pair(self, model: str, mode: int) -> tuple[ModeDetector | None, ModeDetector | None]:
        get = self._modes.get
        return get(AlarmKey(model, mode, "frequency")), get(AlarmKey(model, mode, "damping"))

    def warming_up(self, model: str, mode: int) -> bool:
        """Whether a mode has no tracked estimate yet in this pass (its window is filling)."""
        f = self._pair(model, mode)[0]
        return f is None or f.n_seen == 0

    def tracking_status(self, model: str, mode: int) -> tuple[bool, str | None]:
        """Return whether a mode is tracked and, when not, why (:func:`.gate.tracking_status`)."""
        return tracking_status(self.th, *self._pair(model, mode))

    def trackable(self, model: str, mode: int) -> bool:
        """Whether the tracker locks on this mode, as operated (:func:`.gate.trackable`)."""
        return trackable(self.th, *self._pair(model, mode))

    # ------------------------------------------------------------------ operator actions
    def get(self, alarm_id: str) -> AlarmInfo:
        """Return one alarm; NotFoundError when unknown."""
        a = self.alarms.get(alarm_id)
        if a is None:
            raise NotFoundError(f"session {self.session} has no alarm {alarm_id!r}")
        return a

    def _replace(self, a: AlarmInfo) -> AlarmInfo:
        self.alarms[a.id] = a
        for key, slot in self._slots.items():
            if slot.alarm is not None and slot.alarm.id == a.id:
                self._slots[key] = dataclasses.replace(slot, alarm=a)
        self.db.save(self.session, a)
        return a

    def acknowledge(self, alarm_id: str, *, author: str, reason: str = "") -> AlarmInfo:
        """Mark an alarm acknowledged by ``author`` for ``reason`` (both kept, with the time)."""
        a = self.get(alarm_id)
        return self._replace(
            a.model_copy(
                update={
                    "acknowledged": True,
                    "acknowledged_by": author,
                    "ack_reason": reason or None,
                    "acknowledged_utc": utc_now(),
                }
            )
        )

    def shelve(
        self,
        alarm_id: str,
        *,
        author: str,
        reason: str,
        duration_s: float,
        replay: tuple[float, float, float | None] | None = None,
    ) -> AlarmInfo:
        """Shelve an alarm for ``duration_s`` of wall-clock time (author and reason kept).

        An operator shelves for a time of their own day, whatever the replay speed: the
        shelve ends at ``shelved_until_utc``. For a replay, ``replay`` is its
        ``(position_s, speed, duration_s)`` and the alarm also says the session time the
        shelve ends at at that speed (``shelved_until_replay_s``), or null when that is past
        the recording's end or the speed is "as fast as possible" (0).
        """
        a = self.get(alarm_id)
        until = datetime.now(UTC) + timedelta(seconds=duration_s)
        replay_end: float | None = None
        if replay is not None:
            position_s, speed, length_s = replay
            end = position_s + duration_s * speed
            if speed > 0 and (length_s is None or end <= length_s):
                replay_end = end
        return self._replace(
            a.model_copy(
                update={
                    "shelved_until_s": None,
                    "shelved_until_utc": until.strftime("%Y-%m-%dT%H:%M:%SZ"),
                    "shelved_until_replay_s": replay_end,
                    "shelved_by": author,
                    "shelve_reason": reason,
                }
            )
        )

    def list(self) -> builtins.list[AlarmInfo]:
        """Every alarm so far, oldest first, with its suppression by design (see query)."""
        return with_suppression(builtins.list(self.alarms.values()))

    def views(self, changed: builtins.list[AlarmInfo]) -> builtins.list[AlarmInfo]:
        """Return the changed alarms as the list shows them, for their frames.

        A model-wide alarm that changed changes the suppression of its model's per-mode
        alarms (every model's, for ``no_data``): those open ones come too.
        """
        if not changed:
            return []
        ids = {a.id for a in changed}
        wide = {a.model for a in changed if a.mode is None}
        return [
            a
            for a in self.list()
            if a.id in ids
            or (a.mode is not None and a.state != "resolved" and (a.model in wide or "*" in wide))
        ]

    def limits(
        self, model: str, mode: int, kind: str, reference: float
    ) -> dict[str, builtins.list[float]] | None:
        """Return the MINOR and MAJOR set limits (in the quantity's unit), once calibrated."""
        det = self._modes.get(AlarmKey(model, mode, kind))  # type: ignore[arg-type]
        return None if det is None else det.limits(reference)

    def calibrations(self) -> dict[str, dict[str, Any]]:
        """Return the reference-period calibration of every tracked quantity."""
        out = {}
        cals = [(k.model, k.mode, k.kind, d.calibration) for k, d in self._modes.items()]
        cals += [(m, None, "observer_health", d.calibration) for m, d in self._health.items()]
        for model, mode, kind, c in cals:
            if c is not None:
                out[f"{model}/{mode}/{kind}"] = {
                    "baseline": c.baseline,
                    "spread": c.spread,
                    "n": c.n,
                }
        return out
