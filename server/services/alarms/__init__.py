"""Drift alarms: detectors, an explicit lifecycle per (model, mode, kind), persisted in SQLite.

- :mod:`.store`: the SQLite table (:class:`AlarmDB`);
- :mod:`.lifecycle`: the states (an enum), the transition table and a pure ``step``;
- :mod:`.detectors`: the mode detectors (frequency CUSUM, running-median drift);
- :mod:`.health`: the model-wide detectors (observer health, no data);
- :mod:`.stats`: alarm-system performance (rates, chattering, stale, bad actors);
- :mod:`.sensors`: readout faults (dead, saturated, stepping sensor): INVALID, and the
  frequency and damping estimates whose window holds one are not judged;
- :mod:`.engine`: :class:`AlarmEngine`, the alarms of one session.
"""

from .engine import AlarmEngine
from .lifecycle import TRANSITIONS, AlarmKey, AlarmState, Reading
from .stats import AlarmStats, alarm_stats
from .store import AlarmDB
from .thresholds import Thresholds

__all__ = [
    "TRANSITIONS",
    "AlarmDB",
    "AlarmEngine",
    "AlarmKey",
    "AlarmState",
    "AlarmStats",
    "Reading",
    "Thresholds",
    "alarm_stats",
]
