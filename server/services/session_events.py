"""A session's dispatch of its pipeline's events: to the alarms, the trends and the frames.

:class:`EventDispatch` holds what the frames of a session are built from (each model's
mode table, the modes' latest estimates, the trend store, the newest ``modes`` and
``health`` frame per model) and publishes the frames of each worker call's events. The
blocks of one worker call arrive together: only each model's newest ``modes`` and
``health`` frame of them is sent (the publisher's batch). The session calls it under its
lock; nothing here awaits.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from pydantic import BaseModel

from ..messages import AlarmInfo, AlarmMessage, HealthMessage, ModesMessage
from .agreement import AgreementMonitor
from .alarms import AlarmEngine
from .events import BlockEvent, BodeEvent, Event, NoDataEvent, TrackEvent
from .pipeline import PipelineConfig
from .publisher import Publisher
from .translate import (
    Estimate,
    Warmup,
    bode_message,
    estimate,
    health_message,
    modes_message,
    static_frames,
    trend_messages,
)
from .trends import TrendStore

__all__ = ["EventDispatch"]


class EventDispatch:
    """Events of one session's pipeline -> alarms, trends and published frames."""

    def __init__(
        self,
        cfg: PipelineConfig,
        publisher: Publisher,
        alarms: AlarmEngine,
        position_s: Callable[[], float],
        *,
        fill_start_s: float = 0.0,
    ) -> None:
        self.cfg = cfg
        self.publisher = publisher
        self.alarms = alarms
        self._position_s = position_s
        self.trends = TrendStore()
        self.static_frames: list[BaseModel] = []
        self.latest_modes: dict[str, ModesMessage] = {}
        self.latest_health: dict[str, HealthMessage] = {}
        self.fill_start_s = fill_start_s  # where the tracking windows started filling
        self._estimates: dict[str, dict[int, Estimate]] = {}
        self._refs: dict[str, list[dict[str, Any]]] = {}
        self._static: dict[str, dict[str, Any]] = {}  # each model's entry of the info
        #: whether any mode has had a tracked estimate since the session opened
        self.estimated = False
        self.agreement = AgreementMonitor([])  # LVDT against accelerometer observers

    @property
    def warm_s(self) -> float:
        """Session time until the first estimate: the shorter of a window and the least one."""
        c = self.cfg
        return float(min(c.tracking_window_s, c.tracking_min_window_s))

    @property
    def tracked_modes(self) -> int:
        """How many modes of the session's models the pipeline tracks."""
        return sum(1 for refs in self._refs.values() for r in refs if not r.get("not_tracked"))

    def load(self, info: dict[str, Any]) -> None:
        """Take the pipeline's static info (each model's mode table and static frames)."""
        for m in info.get("models", []):
            self._static[m["model"]] = m
            self._refs[m["model"]] = m["modes"]
            self._estimates.setdefault(m["model"], {})
        self.static_frames = static_frames(info, self._position_s())
        self.agreement = AgreementMonitor.for_session(self.cfg.models, self._refs)

    def windows_restart(self, t_s: float) -> None:
        """Note that the worker's tracking windows fill again from ``t_s`` (a seek, a loop).

        The modes' last estimates belong to another stretch of the recording: they are
        dropped, and each mode warms up again until the tracker has an estimate from the
        new stretch (or its window is full).
        """
        self.fill_start_s = t_s
        for st in self._estimates.values():
            st.clear()
        self.agreement.reset()  # session time starts again: its windows would mix

    def handle(self, events: list[Event]) -> None:
        """Dispatch one worker call's events and publish their frames (coalesced)."""
        self.publisher.begin_batch()
        try:
            self._handle_events(events)
        finally:
            self.publisher.end_batch()

    def _handle_events(self, events: list[Event]) -> None:
        changed: list[AlarmInfo] = []
        for ev in events:
            match ev:
                case BlockEvent():
                    changed += self._on_block(ev)
                    changed += self.alarms.observe_data(ev.t, True)
                    changed += self.alarms.observe_sensors(ev.t, ev.sensor_faults)
                case TrackEvent():
                    changed += self._on_track(ev)
                case BodeEvent() if ev.model in self._static:
                    self.publisher.publish(bode_message(ev, self._static[ev.model]))
                case NoDataEvent():
                    changed += self.alarms.observe_data(ev.t, False)
        agreement, more = self.agreement.step(
            events, self._position_s(), self.alarms.observe_agreement
        )
        changed += more
        for frame in agreement:
            self.publisher.publish(frame)
        # the newest rows go first, as they did uncoalesced: behind 50 clients' trend frames
        # they reached them ~70 ms later (bench/server.py p95 latency 83 -> 154 ms)
        self.publisher.end_batch()
        t = self._position_s()
        for a in self.alarms.views(changed):
            self.publisher.publish(AlarmMessage(t=t, alarm=a))
        fresh = {res: self.trends.take_fresh(res) for res in ("1s", "1m")}
        for msg in trend_messages(fresh, t):
            self.publisher.publish(msg)

    def _on_block(self, ev: BlockEvent) -> list[AlarmInfo]:
        mid, t = ev.model, ev.t
        refs = self._refs.get(mid, [])
        for k, r in enumerate(refs):
            self.trends.add(f"{mid}/{r['index']}/amplitude", t, ev.amplitude[k])
        warm = Warmup(self.fill_start_s, self.warm_s)
        est = self._estimates.setdefault(mid, {})
        msg = modes_message(ev, refs, est, self.alarms, warm)
        self.latest_modes[mid] = msg
        self.publisher.publish(msg)
        self.trends.add(f"{mid}/nis", t, ev.nis)
        health = health_message(ev)
        self.latest_health[mid] = health
        self.publisher.publish(health)
        return self.alarms.observe_health(t, mid, ev.nis / max(1, ev.p))

    def _on_track(self, ev: TrackEvent) -> list[AlarmInfo]:
        mid, mode, t = ev.model, ev.mode, ev.t
        ref = next((r for r in self._refs.get(mid, []) if r["index"] == mode), None)
        if ref is None:
            return []
        self.trends.add(f"{mid}/{mode}/frequency_hz", t, ev.frequency_hz)
        self.trends.add(f"{mid}/{mode}/damping_ratio", t, ev.damping_ratio)
        changed = self.alarms.observe_mode(
            t,
            mid,
            mode,
            "frequency",
            ev.frequency_hz,
            ref["frequency_hz"],
            ev.frequency_sigma_hz,
            ev.window_s,
            fit_sigma=ev.fit_frequency_sigma_hz,
        )
        changed += self.alarms.observe_mode(
            t,
            mid,
            mode,
            "damping",
            ev.damping_ratio,
            ref["damping_ratio"],
            ev.damping_sigma,
            ev.window_s,
        )
        self._estimates.setdefault(mid, {})[mode] = estimate(ev, ref["frequency_hz"])
        self.estimated = True
        return changed
