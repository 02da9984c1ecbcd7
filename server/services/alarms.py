"""Drift alarms: an explicit state machine per (model, mode, kind), persisted in SQLite.

Lifecycle (Grafana's): ``pending`` when a score crosses the set threshold, ``firing``
when it stays above for ``hold_s``, ``resolved`` when it stays below the (lower) clear
threshold for ``hold_s``; a pending alarm that falls back below clear is resolved without
having fired (``fired_s`` null). Severity (EPICS): MINOR above ``set_sigma``, MAJOR above
``major_sigma``, INVALID for no data or a broken observer (NIS non-finite or far off).

Frequency alarms (``frequency_statistic="cusum"``, the default) are a two-sided CUSUM of
the tracked relative drift in units calibrated over the reference period, each overlapping
window weighted by the new data it brings, its threshold from the stated false-alarm rate
(:meth:`AlarmEngine._observe_cusum`, :func:`cusum_threshold`): a step or drift is found
about as soon as the windows holding it have accumulated the evidence, not after a median
of five windows has turned. ``bench/detection.py``: IP-x -3 % over 30 min fires 31 min
after onset, 1 % chain steps 90-510 s after, none in 4 h stationary.

Damping alarms (and frequency alarms with ``frequency_statistic="median"``) use a running
median of the last ``smooth_estimates`` (5) tracked relative drifts ``f / f_model - 1`` of
a mode. A median, not a mean: the tracker sometimes matches a
neighbouring mode's pole for one or two windows (the two IP translation modes are 11 %
apart), and those isolated windows must not reset a pending alarm. Successive windows
overlap, so five of them rest on ``W + 4 dt`` seconds of data, not ``5 W``: the physics
limit of the median is the single window's times ``sqrt(W / (W + 4 dt))``. During the
first ``reference_period_s`` (1800 s, one full IP window) of a session the estimates are
collected; their median is the baseline and their robust spread (of single windows, so
conservative for the median), never below ``floor_factor`` (1.5) times the median's
limit, is the unit (:func:`observer.calibrate`).
Frequency alarms set at the threshold that gives ``false_alarms_per_day`` (0.1) per mode
for Gaussian medians decorrelating over ``W + 4 dt`` (:func:`_set_for_rate`: 3.0 sigmas for
an IP mode's 30-minute windows, 3.3 to 3.5 for the chain modes' 5- to 10-minute ones) and
clear 1.5 sigmas lower; damping alarms (whose estimates scatter more) at 6 and 4. The hold
is ``hold_estimates`` (2) estimate intervals of the mode (``hold_s`` for health and data
alarms), so an IP mode updated every 3 minutes must stay above set for two more
estimates, a 0.6 Hz mode for one minute.

Only modes the tracker locks on alarm (:meth:`AlarmEngine.trackable`): over the reference
period the tracked damping's median within a factor 3 of the model's, and the single-window
frequency scatter at most 1.5 times its physics limit. The rest (weakly excited or spurious
modes of an identified model) are tracked and published but never alarm.

False-alarm rate: the stated 0.1 per trackable mode per day (0.6 a day for the demo
model's six) assumes Gaussian, calibrated medians; ``bench/detection.py`` measured none in
4 h of stationary data and one in 3 h of the step sessions' other modes.

Every change is written to ``alarms.sqlite`` (stdlib ``sqlite3``) under the data dir, so
the alarms of a session survive a server or worker restart; acknowledge and shelve
(author, reason, expiry) are stored with them.
"""

from __future__ import annotations

import builtins
import math
import sqlite3
import threading
import uuid
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

import scipy.special

from observer import Calibration, calibrate, drift_score

from ..messages import AlarmInfo
from .errors import NotFoundError

__all__ = ["AlarmDB", "AlarmEngine", "Thresholds"]

Kind = Literal["frequency", "damping", "observer_health", "no_data"]

_COLUMNS = (
    "id",
    "session",
    "model",
    "mode",
    "kind",
    "state",
    "severity",
    "since_s",
    "fired_s",
    "value",
    "reference",
    "acknowledged",
    "acknowledged_by",
    "shelved_until_s",
    "shelved_by",
    "shelve_reason",
    "message",
    "pass_number",
    "since_utc",
)

# columns added after the first release: (name, SQL type and default), added to older files
_ADDED_COLUMNS = (("pass_number", "INTEGER DEFAULT 1"), ("since_utc", "TEXT"))


def _utc_now() -> str:
    """Return the current UTC time, ISO 8601 to the second (``2026-12-13T19:46:40Z``)."""
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


@dataclass(frozen=True)
class Thresholds:
    """Set/clear thresholds (in calibrated sigmas), hold time and reference period."""

    set_sigma: float = 4.0
    clear_sigma: float = 2.5
    major_sigma: float = 8.0
    hold_s: float = 180.0
    reference_period_s: float = 1800.0
    min_reference_points: int = 5
    floor_factor: float = 1.5
    damping_set_sigma: float = 6.0
    damping_clear_sigma: float = 4.0
    health_set: float = 4.0
    health_clear: float = 2.0
    health_invalid: float = 50.0
    smooth_estimates: int = 5
    hold_estimates: int = 2
    max_excess: float = 1.5
    min_gate_points: int = 10
    false_alarms_per_day: float | None = 0.1
    max_damping_ratio_error: float = 3.0
    max_reference_damping: float = 0.3
    frequency_statistic: Literal["cusum", "median"] = "cusum"
    design_shift: float = 0.01
    cusum_h: float = 4.0
    cusum_min_h: float = 0.5
    cusum_clear: float = 0.5
    min_unit: float = 5e-4


class AlarmDB:
    """The alarm table in SQLite (one connection, guarded by a lock)."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(str(path), check_same_thread=False, isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute(
            "CREATE TABLE IF NOT EXISTS alarms (id TEXT PRIMARY KEY, session TEXT, model TEXT,"
            " mode INTEGER, kind TEXT, state TEXT, severity TEXT, since_s REAL, fired_s REAL,"
            " value REAL, reference REAL, acknowledged INTEGER, acknowledged_by TEXT,"
            " shelved_until_s REAL, shelved_by TEXT, shelve_reason TEXT, message TEXT,"
            " ack_reason TEXT, updated REAL DEFAULT (julianday('now')))"
        )
        self._db.execute("CREATE INDEX IF NOT EXISTS by_session ON alarms (session)")
        have = {r[1] for r in self._db.execute("PRAGMA table_info(alarms)")}
        for name, decl in _ADDED_COLUMNS:  # an older file keeps its history
            if name not in have:
                self._db.execute(f"ALTER TABLE alarms ADD COLUMN {name} {decl}")

    def save(self, session: str, a: AlarmInfo) -> None:
        """Insert or update one alarm."""
        d = a.model_dump()
        row = [d["id"], session] + [d[c] for c in _COLUMNS[2:]]
        row = [None if isinstance(v, float) and not math.isfinite(v) else v for v in row]
        marks = ", ".join("?" * len(_COLUMNS))
        q = f"INSERT OR REPLACE INTO alarms ({', '.join(_COLUMNS)}) VALUES ({marks})"
        with self._lock:
            self._db.execute(q, row)

    def load(self, session: str) -> list[AlarmInfo]:
        """Every alarm of a session, oldest first."""
        with self._lock:
            cur = self._db.execute(
                f"SELECT {', '.join(_COLUMNS)} FROM alarms WHERE session = ? ORDER BY rowid",
                (session,),
            )
            rows = cur.fetchall()
        out = []
        for r in rows:
            d = dict(zip(_COLUMNS, r, strict=True))
            d.pop("session")
            d["acknowledged"] = bool(d["acknowledged"])
            d["pass_number"] = int(d["pass_number"] or 1)
            out.append(AlarmInfo(**d))
        return out

    def close(self) -> None:
        """Close the connection."""
        with self._lock:
            self._db.close()


@dataclass
class _Track:
    """State of one (model, mode, kind)."""

    values: list[float] = field(default_factory=list)
    floors: list[float] = field(default_factory=list)
    windows: list[float] = field(default_factory=list)
    ref_window_s: float = math.nan
    calibration: Calibration | None = None
    alarm: AlarmInfo | None = None
    above_since: float | None = None
    below_since: float | None = None
    recent: list[tuple[float, float]] = field(default_factory=list)
    raw: list[tuple[float, float]] = field(default_factory=list)
    excess: float = math.nan
    span_s: float = 0.0
    fit: list[tuple[float, float, float]] = field(default_factory=list)
    unit: float = math.nan
    k: float = math.nan
    h: float = math.nan
    s_pos: float = 0.0
    s_neg: float = 0.0
    last_t: float = math.nan
    n_seen: int = 0
    n_valid: int = 0
    ref_seen: int = 0
    fit_based: int = 0
    reference: float = math.nan


def _set_for_rate(per_day: float, independent_s: float) -> float:
    """Return the set threshold (sigmas) giving ``per_day`` false alarms of one mode.

    The running median decorrelates over about ``independent_s`` (a window plus the
    median's span), so a day holds ``86400 / independent_s`` independent values; each
    exceeds ``z`` in magnitude with probability ``erfc(z / sqrt 2)``. Never below 2.5.
    """
    n = 86400.0 / max(independent_s, 1.0)
    p = min(0.5, per_day / n)
    return max(2.5, float(scipy.special.ndtri(1.0 - p / 2.0)))


def cusum_threshold(k: float, arl: float) -> float:
    """Return the decision interval ``h`` of a one-sided CUSUM with average run length ``arl``.

    For unit-variance normal increments and reference value ``k`` (Siegmund 1985,
    *Sequential Analysis*, eq. 2.57, p. 27; Montgomery 2009, *Statistical Quality
    Control*, 6th ed., p. 416): ``ARL0 = (exp(2 k b) - 2 k b - 1) / (2 k^2)`` with
    ``b = h + 1.166``; solved for ``h`` (``arl`` in independent samples).
    """

    def arl_of(h: float) -> float:
        b = 2 * k * (h + 1.166)
        return (math.expm1(b) - b) / (2 * k * k)

    lo, hi = -1.166, min(200.0, 700.0 / (2 * k) - 1.166)  # exp overflows past 709
    if arl_of(0.0) >= arl or arl_of(hi) < arl:
        return 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if arl_of(mid) < arl:
            lo = mid
        else:
            hi = mid
    return hi


def _excess(raw: builtins.list[tuple[float, float]]) -> float:
    """Robust spread of ``(value - median) / sigma``: scatter in units of the physics limit."""
    if len(raw) < 3:
        return math.inf
    vals = sorted(v for v, _ in raw)
    med = vals[len(vals) // 2]
    r = sorted(abs(v - med) / s for v, s in raw)
    return 1.4826 * r[len(r) // 2]


class AlarmEngine:
    """The alarms of one session."""

    def __init__(self, db: AlarmDB, session: str, thresholds: Thresholds | None = None) -> None:
        self.db = db
        self.session = session
        self.th = thresholds or Thresholds()
        self._tracks: dict[tuple[str, int | None, str], _Track] = {}
        self._start_s: float | None = None
        self.alarms: dict[str, AlarmInfo] = {a.id: a for a in db.load(session)}
        for a in self.alarms.values():
            if a.state != "resolved":
                self._tracks.setdefault((a.model, a.mode, a.kind), _Track()).alarm = a
        # a session with history (the demo after a restart) goes on with a new pass
        self.pass_number = 1 + max((a.pass_number for a in self.alarms.values()), default=0)
        self._pass_has_data = False

    def new_pass(self, t_s: float, reason: str) -> list[AlarmInfo]:
        """Start the session's data again (a replay looped or restarted from its start).

        Session time goes back, so the open alarms of the previous pass are resolved (their
        message says why; history is kept) and every mode is calibrated again from the new
        pass's reference period. Returns the alarms that changed. The alarms of the new pass
        carry the next :attr:`pass_number` (a pass that saw no data keeps its number).
        """
        changed = []
        now = _utc_now()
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
        self._tracks = {}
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
        tr = self._tracks.setdefault((model, mode, kind), _Track())
        tr.reference = reference
        tr.n_seen += 1
        tr.n_valid += int(math.isfinite(value))
        if kind == "frequency" and self.th.frequency_statistic == "cusum":
            return self._observe_cusum(
                tr, t_s, model, mode, value, reference, sigma, window_s, fit_sigma
            )
        raw = value / reference - 1.0 if reference else math.nan
        raw_sigma = sigma / abs(reference) if reference else math.nan
        rel, rel_sigma, step_s = self._smooth(tr, t_s, raw, raw_sigma, window_s)
        if tr.calibration is None:
            if math.isfinite(raw) and raw_sigma > 0:
                tr.raw.append((raw, raw_sigma))
            # the reference spread is that of single windows (a conservative unit for the
            # median, which scatters less); the floor is the median's physics limit
            if math.isfinite(raw):
                tr.values.append(raw)
                tr.floors.append(rel_sigma if math.isfinite(rel_sigma) else raw_sigma)
                tr.windows.append(window_s)
            if (
                t_s - self._start_s >= self.th.reference_period_s
                and len(tr.values) >= self.th.min_reference_points
            ):
                finite = [f for f in tr.floors if math.isfinite(f)]
                # successive windows overlap, so their spread understates the estimator's
                # noise; the physics limit (times floor_factor) bounds it from below
                mid = sorted(finite)[len(finite) // 2] if finite else 0.0
                floor = self.th.floor_factor * mid
                tr.calibration = calibrate(tr.values, floor=floor)
                tr.excess = _excess(tr.raw)
                tr.ref_seen = tr.n_seen
                wins = sorted(w for w in tr.windows if math.isfinite(w))
                tr.ref_window_s = wins[len(wins) // 2] if wins else math.nan
            return []
        if not math.isfinite(rel) or not self.trackable(model, mode):
            return []
        cal = tr.calibration
        if math.isfinite(tr.ref_window_s) and math.isfinite(window_s) and window_s > 0:
            scale = math.sqrt(min(1.0, tr.ref_window_s / window_s))
            spread = max(cal.spread * scale, self.th.floor_factor * rel_sigma)
            cal = Calibration(cal.baseline, spread, cal.n)
        z = abs(drift_score(rel, cal))
        set_at, clear_at = self.th.set_sigma, self.th.clear_sigma
        fa = self.th.false_alarms_per_day
        if fa is not None and fa > 0 and kind == "frequency" and math.isfinite(window_s):
            set_at = _set_for_rate(fa, window_s + tr.span_s)
            clear_at = set_at - (self.th.set_sigma - self.th.clear_sigma)
        if kind == "damping":  # damping estimates scatter far more than frequencies
            set_at, clear_at = self.th.damping_set_sigma, self.th.damping_clear_sigma
        sev = "MAJOR" if z >= max(self.th.major_sigma, 2 * set_at) else "MINOR"
        msg = (
            f"{kind} of mode {mode} of model {model} is {value:.6g} against {reference:.6g} "
            f"({z:.1f} sigma from the reference period)"
        )
        return self._step(
            tr,
            t_s,
            model,
            mode,
            kind,
            z,
            set_at,
            clear_at,
            sev,
            value,
            reference,
            msg,
            hold_s=self.th.hold_estimates * step_s if step_s > 0 else self.th.hold_s,
        )

    def _observe_cusum(
        self,
        tr: _Track,
        t_s: float,
        model: str,
        mode: int,
        value: float,
        reference: float,
        sigma: float,
        window_s: float,
        fit_sigma: float,
    ) -> list[AlarmInfo]:
        """Two-sided CUSUM of the tracked relative frequency drift (Page 1954).

        Each estimate ``r = f / f_model - 1`` is standardised by the mode's unit ``u``
        (the reference period's median sigma, the fit's or else the physics limit, times
        the reference's excess scatter in those sigmas, never below ``min_unit``) around
        the reference median ``b``: ``z = (r - b) / u``.
        Successive windows overlap: an estimate ``dt`` after the previous one from a
        window ``W`` brings ``dt / W`` of new data, so it enters with weight
        ``w = min(1, dt / W)``; ``W / dt`` overlapping estimates (correlation ``1 - j dt /
        W`` at lag ``j``) then add to the variance of one independent estimate and the sums
        behave as a CUSUM over independent windows: ``S+ = max(0, S+ + w (z - k))``, ``S-``
        likewise for ``-z``. ``k`` is half the design shift (``design_shift``, 1 %) in units
        (Page's optimal reference, Montgomery 2009, p. 410); ``h`` gives
        ``false_alarms_per_day`` per mode with two sides over ``86400 / W`` windows a day
        (:func:`cusum_threshold`). ``z`` is clipped so that one window (a neighbour's pole
        matched once) moves ``S`` by at most ``h / 2``. The alarm pends when ``max(S+, S-)``
        exceeds ``h``, fires one estimate later if still above, and resolves below
        ``cusum_clear h`` (``S`` is capped at ``2 h`` while firing, so it clears within
        ``1.5 h / k`` windows of the drift going away).
        """
        raw = value / reference - 1.0 if reference else math.nan
        raw_sigma = sigma / abs(reference) if reference else math.nan
        fit_rel = fit_sigma / abs(reference) if reference else math.nan
        unit_sigma = fit_rel if math.isfinite(fit_rel) and fit_rel > 0 else raw_sigma
        if tr.calibration is None:
            if math.isfinite(raw) and raw_sigma > 0:
                tr.raw.append((raw, raw_sigma))
            if math.isfinite(raw) and unit_sigma > 0:
                tr.fit.append((raw, unit_sigma, window_s))
                tr.values.append(raw)
                tr.fit_based += int(unit_sigma == fit_rel)
            if (
                t_s - (self._start_s or 0.0) >= self.th.reference_period_s
                and len(tr.values) >= self.th.min_reference_points
            ):
                tr.calibration = calibrate(tr.values)
                tr.excess = _excess(tr.raw)
                tr.ref_seen = tr.n_seen
                b = tr.calibration.baseline
                e = _excess([(v, s) for v, s, _ in tr.fit])
                sig = sorted(s for _, s, _ in tr.fit)[len(tr.fit) // 2]
                wins = sorted(w for _, _, w in tr.fit if math.isfinite(w))
                tr.ref_window_s = wins[len(wins) // 2] if wins else math.nan
                # the baseline itself is known only from the reference period's
                # independent windows: its error adds to every later comparison
                span = t_s - (self._start_s or 0.0)
                n_eff = max(1.0, span / tr.ref_window_s) if math.isfinite(tr.ref_window_s) else 1
                # an outputs-only tracker is never taken to beat the physics limit by more
                # than the gate lets through (its scatter has heavier tails than a short
                # reference shows: bench/detection.py --excitation-rms 0)
                lo = 1.0
                if 2 * tr.fit_based < len(tr.fit) and math.isfinite(self.th.max_excess):
                    lo = max(1.0, self.th.max_excess)
                tr.unit = max(lo, e if math.isfinite(e) else lo) * math.sqrt(1 + 1 / n_eff)
                tr.calibration = Calibration(
                    b, max(tr.unit * sig, self.th.min_unit), len(tr.values)
                )
                tr.last_t = t_s
            return []
        if not math.isfinite(raw) or not self.trackable(model, mode):
            return []
        if math.isfinite(tr.last_t) and t_s < tr.last_t:
            tr.s_pos = tr.s_neg = 0.0  # the session was sought back
        dt = t_s - tr.last_t if math.isfinite(tr.last_t) and t_s > tr.last_t else math.nan
        tr.last_t = t_s
        W = window_s if math.isfinite(window_s) and window_s > 0 else tr.ref_window_s
        w = min(1.0, dt / W) if math.isfinite(dt) and math.isfinite(W) and W > 0 else 1.0
        cal = tr.calibration
        # one unit for the whole session (a per-window sigma would move k and h with every
        # window); the reference's windows may be shorter than today's (the IP's grow
        # during the reference period): the unit shrinks with sqrt(T_ref / T), never grows
        scale = 1.0
        if math.isfinite(tr.ref_window_s) and math.isfinite(W) and W > 0:
            scale = math.sqrt(min(1.0, tr.ref_window_s / W))
        unit = max(cal.spread * scale, self.th.min_unit)
        z = (raw - cal.baseline) / unit
        k = max(0.5, 0.5 * self.th.design_shift / unit)
        fa = self.th.false_alarms_per_day
        if fa is not None and fa > 0:
            per_day = 86400.0 / (W if math.isfinite(W) and W > 0 else max(dt, 1.0))
            h = max(self.th.cusum_min_h, cusum_threshold(k, 2.0 * per_day / fa))
        else:
            h = self.th.cusum_h
        tr.k, tr.h = k, h
        c = k + 0.5 * h / w
        zc = max(-c, min(c, z))
        tr.s_pos = max(0.0, tr.s_pos + w * (zc - k))
        tr.s_neg = max(0.0, tr.s_neg + w * (-zc - k))
        firing = tr.alarm is not None and tr.alarm.state == "firing"
        if firing:
            tr.s_pos, tr.s_neg = min(tr.s_pos, 2 * h), min(tr.s_neg, 2 * h)
        score = max(tr.s_pos, tr.s_neg) / h
        major = abs(z) >= max(self.th.major_sigma, 4 * k)
        msg = (
            f"frequency of mode {mode} of model {model} is {value:.6g} against {reference:.6g} "
            f"({100 * (raw - cal.baseline):+.3g} % from the reference period, "
            f"{z:+.1f} of its {100 * unit:.2g} % units; CUSUM {score:.1f} h)"
        )
        out = self._step(
            tr,
            t_s,
            model,
            mode,
            "frequency",
            score,
            1.0,
            self.th.cusum_clear,
            "MAJOR" if major else "MINOR",
            value,
            reference,
            msg,
            hold_s=dt if math.isfinite(dt) else 0.0,
        )
        if tr.alarm is not None and tr.alarm.state == "resolved" and out:
            tr.s_pos = tr.s_neg = 0.0
        return out

    def warming_up(self, model: str, mode: int) -> bool:
        """Whether a mode has no tracked estimate yet in this pass (its window is filling)."""
        f = self._tracks.get((model, mode, "frequency"))
        return f is None or f.n_seen == 0

    def tracking_status(self, model: str, mode: int) -> tuple[bool, str | None]:
        """Return whether a mode is tracked and, when not, why (for the dashboard)."""
        f = self._tracks.get((model, mode, "frequency"))
        if f is None or f.n_seen == 0:
            return False, "no tracked estimate yet: the mode's window is still filling"
        if f.n_valid == 0:
            return False, "the tracker matched no pole to this mode in any window so far"
        if self._overdamped(model, mode):
            zeta = self._tracks[(model, mode, "damping")].reference
            return False, (
                f"the model's damping ratio is {zeta:.2g}: an overdamped pole pair, "
                "not a resonance, so it has no frequency to drift"
            )
        if f.calibration is None or self.trackable(model, mode):
            return True, None
        if len(f.raw) < self.th.min_gate_points:
            return False, (
                f"the tracker matched a pole to this mode in only {len(f.raw)} of "
                f"{f.ref_seen} windows of the reference period"
            )
        d = self._tracks.get((model, mode, "damping"))
        r = self.th.max_damping_ratio_error
        if d is None or d.calibration is None:
            return False, "no damping estimate over the reference period"
        ratio = 1.0 + d.calibration.baseline
        if not (1.0 / r <= ratio <= r):
            return False, (
                f"tracked damping {ratio:.2g} times the model's over the reference period: "
                "the tracker does not lock on this mode"
            )
        return False, (
            f"tracked frequency scatter {f.excess:.2g} times the physics limit over the "
            "reference period (weakly excited or spurious mode)"
        )

    def _overdamped(self, model: str, mode: int) -> bool:
        """Whether the model's own damping ratio for this mode is past a resonance's.

        Identified models carry a few pole pairs at damping ratios of 0.4 to 1 (noise
        dynamics, not modes of the suspension); the tracker can still match a pole to
        them, and their frequency alarms were spurious.
        """
        d = self._tracks.get((model, mode, "damping"))
        return d is not None and d.reference >= self.th.max_reference_damping

    def trackable(self, model: str, mode: int) -> bool:
        """Whether the tracker locks on this mode (judged from the reference period).

        A mode is alarmed on only when, over the reference period, its tracked damping's
        median is within ``max_damping_ratio_error`` times the model's (a tracker that
        reports ten times the damping is fitting noise or a neighbour, not this mode) and
        the robust spread of its single-window frequencies, in units of each window's
        physics limit, is at most ``max_excess`` (``bench/detection.py``: in the
        simulator the well-excited modes' reference scatter is 0.2 to 1.0 times the limit,
        the weak or spurious ones 1.9 to 14 times). Modes that fail this raise no frequency
        or damping alarm; their estimates are still published.
        """
        f = self._tracks.get((model, mode, "frequency"))
        d = self._tracks.get((model, mode, "damping"))
        if f is None or f.calibration is None or self._overdamped(model, mode):
            return False
        if len(f.raw) < self.th.min_gate_points:
            # too short a reference to judge the tracker: the benefit of the doubt, unless
            # it had many windows and matched a pole in few (then it is not locked on)
            return f.ref_seen < 2 * self.th.min_gate_points
        if d is None or d.calibration is None:
            return False
        r = self.th.max_damping_ratio_error
        ratio = 1.0 + d.calibration.baseline
        if not (1.0 / r <= ratio <= r):
            return False
        return bool(f.excess <= self.th.max_excess)

    def _smooth(
        self, tr: _Track, t_s: float, rel: float, rel_sigma: float, window_s: float
    ) -> tuple[float, float, float]:
        """Return the running median of the last ``smooth_estimates`` relative drifts.

        Also returns its physics-limit sigma and the interval between estimates.
        A median of ``k`` windows of length ``W`` taken every ``dt`` rests on
        ``W + (k - 1) dt`` seconds of data, so its limit is the single window's times
        ``sqrt(W / (W + (k - 1) dt))`` (the windows overlap: averaging them gains only the
        new data they bring). The median, unlike a mean, ignores the isolated windows in
        which the tracker matched a neighbouring mode's pole.
        """
        k = max(1, int(self.th.smooth_estimates))
        if tr.recent and t_s < tr.recent[-1][0]:
            tr.recent.clear()  # the session was sought back: start the median again
        last_t = tr.recent[-1][0] if tr.recent else math.nan
        tr.recent.append((t_s, rel))
        del tr.recent[:-k]
        step = t_s - last_t if math.isfinite(last_t) else 0.0
        vals = [v for _, v in tr.recent if math.isfinite(v)]
        if k == 1:
            return rel, rel_sigma, step
        if len(vals) < (k + 1) // 2 or not math.isfinite(rel):
            return math.nan, rel_sigma, step
        med = (
            float(sorted(vals)[len(vals) // 2])
            if len(vals) % 2
            else float(0.5 * (sorted(vals)[len(vals) // 2 - 1] + sorted(vals)[len(vals) // 2]))
        )
        span = tr.recent[-1][0] - tr.recent[0][0]
        tr.span_s = span
        if math.isfinite(window_s) and window_s > 0:
            rel_sigma = rel_sigma * math.sqrt(window_s / (window_s + span))
        return med, rel_sigma, step

    def observe_health(self, t_s: float, model: str, nis_per_output: float) -> list[AlarmInfo]:
        """Feed the mean NIS per output of one block; return changed alarms."""
        if self._start_s is None:
            self._start_s = t_s
        tr = self._tracks.setdefault((model, None, "observer_health"), _Track())
        if tr.calibration is None:
            if math.isfinite(nis_per_output):
                tr.values.append(nis_per_output)
            if t_s - self._start_s >= min(self.th.reference_period_s, 300.0) and tr.values:
                tr.calibration = calibrate(tr.values)
            if math.isfinite(nis_per_output):
                return []
        base = tr.calibration.baseline if tr.calibration else 1.0
        base = base if base > 0 else 1.0
        ratio = nis_per_output / base if math.isfinite(nis_per_output) else math.inf
        sev = "INVALID" if ratio >= self.th.health_invalid else "MINOR"
        msg = f"observer of model {model}: NIS {ratio:.2g} times its reference level"
        return self._step(
            tr,
            t_s,
            model,
            None,
            "observer_health",
            ratio,
            self.th.health_set,
            self.th.health_clear,
            sev,
            nis_per_output,
            base,
            msg,
        )

    def observe_data(self, t_s: float, present: bool) -> list[AlarmInfo]:
        """Record whether a block had data; a gap raises an INVALID ``no_data`` alarm."""
        self._pass_has_data = True
        tr = self._tracks.setdefault(("*", None, "no_data"), _Track())
        score = 0.0 if present else math.inf
        return self._step(
            tr,
            t_s,
            "*",
            None,
            "no_data",
            score,
            0.5,
            0.5,
            "INVALID",
            0.0 if not present else 1.0,
            1.0,
            "no data from the session's source",
        )

    # ------------------------------------------------------------------ state machine
    def _step(
        self,
        tr: _Track,
        t: float,
        model: str,
        mode: int | None,
        kind: Kind,
        score: float,
        set_at: float,
        clear_at: float,
        severity: str,
        value: float,
        reference: float,
        message: str,
        *,
        hold_s: float | None = None,
    ) -> list[AlarmInfo]:
        hold = self.th.hold_s if hold_s is None else hold_s
        a = tr.alarm
        changed: AlarmInfo | None = None
        val = value if math.isfinite(value) else None
        if a is None or a.state == "resolved":
            if score > set_at:
                tr.above_since = t
                tr.below_since = None
                a = AlarmInfo(
                    id=uuid.uuid4().hex[:12],
                    model=model,
                    mode=mode,
                    kind=kind,
                    state="pending",
                    severity=severity,  # type: ignore[arg-type,unused-ignore]
                    since_s=t,
                    fired_s=None,
                    value=val,
                    reference=reference,
                    message=message,
                    pass_number=self.pass_number,
                )
                changed = a
        elif a.state == "pending":
            if score < clear_at:
                changed = a.model_copy(update={"state": "resolved", "since_s": t, "value": val})
            elif score > set_at and t - a.since_s >= hold:
                changed = a.model_copy(
                    update={
                        "state": "firing",
                        "since_s": t,
                        "fired_s": t,
                        "value": val,
                        "severity": severity,
                        "message": message,
                    }
                )
        elif a.state == "firing":
            if score < clear_at:
                if tr.below_since is None:
                    tr.below_since = t
                if t - tr.below_since >= hold:
                    changed = a.model_copy(update={"state": "resolved", "since_s": t, "value": val})
            else:
                tr.below_since = None
                # between clear and set the severity stays what it was (hysteresis)
                if score > set_at and severity != a.severity:
                    changed = a.model_copy(
                        update={"severity": severity, "value": val, "message": message}
                    )
        if changed is None:
            return []
        prev = tr.alarm
        if prev is None or changed.id != prev.id or changed.since_s != prev.since_s:
            changed = changed.model_copy(update={"since_utc": _utc_now()})
        if changed.shelved_until_s is not None and t >= changed.shelved_until_s:
            changed = changed.model_copy(
                update={"shelved_until_s": None, "shelved_by": None, "shelve_reason": None}
            )
        tr.alarm = changed
        self.alarms[changed.id] = changed
        self.db.save(self.session, changed)
        return [changed]

    # ------------------------------------------------------------------ operator actions
    def get(self, alarm_id: str) -> AlarmInfo:
        """Return one alarm; NotFoundError when unknown."""
        a = self.alarms.get(alarm_id)
        if a is None:
            raise NotFoundError(f"session {self.session} has no alarm {alarm_id!r}")
        return a

    def _replace(self, a: AlarmInfo) -> AlarmInfo:
        self.alarms[a.id] = a
        for tr in self._tracks.values():
            if tr.alarm is not None and tr.alarm.id == a.id:
                tr.alarm = a
        self.db.save(self.session, a)
        return a

    def acknowledge(self, alarm_id: str, *, author: str) -> AlarmInfo:
        """Mark an alarm acknowledged by ``author``."""
        a = self.get(alarm_id)
        return self._replace(a.model_copy(update={"acknowledged": True, "acknowledged_by": author}))

    def shelve(self, alarm_id: str, *, author: str, reason: str, until_s: float) -> AlarmInfo:
        """Shelve an alarm until session time ``until_s`` (author and reason kept)."""
        a = self.get(alarm_id)
        return self._replace(
            a.model_copy(
                update={"shelved_until_s": until_s, "shelved_by": author, "shelve_reason": reason}
            )
        )

    def list(self) -> list[AlarmInfo]:
        """Every alarm so far, oldest first."""
        return list(self.alarms.values())

    def limits(
        self, model: str, mode: int, kind: str, reference: float
    ) -> dict[str, builtins.list[float]] | None:
        """Return the MINOR and MAJOR set limits (in the quantity's unit), once calibrated."""
        tr = self._tracks.get((model, mode, kind))
        if tr is None or tr.calibration is None:
            return None
        c = tr.calibration
        if kind == "frequency" and math.isfinite(tr.k) and math.isfinite(tr.h):
            # a persistent drift beyond (k + h) units fires within about one window
            u = c.spread
            return {
                "MINOR": [
                    reference * (1 + c.baseline - (tr.k + tr.h) * u),
                    reference * (1 + c.baseline + (tr.k + tr.h) * u),
                ],
                "MAJOR": [
                    reference * (1 + c.baseline - max(self.th.major_sigma, 4 * tr.k) * u),
                    reference * (1 + c.baseline + max(self.th.major_sigma, 4 * tr.k) * u),
                ],
            }
        out = {}
        for sev, k in (("MINOR", self.th.set_sigma), ("MAJOR", self.th.major_sigma)):
            out[sev] = [
                reference * (1 + c.baseline - k * c.spread),
                reference * (1 + c.baseline + k * c.spread),
            ]
        return out

    def calibrations(self) -> dict[str, dict[str, Any]]:
        """Return the reference-period calibration of every tracked quantity."""
        out = {}
        for (model, mode, kind), tr in self._tracks.items():
            if tr.calibration is not None:
                c = tr.calibration
                out[f"{model}/{mode}/{kind}"] = {
                    "baseline": c.baseline,
                    "spread": c.spread,
                    "n": c.n,
                }
        return out
