"""Drift alarms: detectors, an explicit lifecycle per (model, mode, kind), persisted in SQLite.

- :mod:`.store`: the SQLite table (:class:`AlarmDB`);
- :mod:`.lifecycle`: the states (an enum), the transition table and a pure ``step``;
- :mod:`.detectors`: one class per detector (frequency CUSUM, running-median drift,
  observer health, no data);
- :mod:`.sensors`: readout faults (dead, saturated, stepping sensor): INVALID, and the
  frequency and damping estimates whose window holds one are not judged;
- :mod:`.engine`: :class:`AlarmEngine`, the alarms of one session.
"""

from .engine import AlarmEngine
from .lifecycle import TRANSITIONS, AlarmKey, AlarmState, Reading
from .store import AlarmDB
from .thresholds import Thresholds

__all__ = [
    "TRANSITIONS",
    "AlarmDB",
    "AlarmEngine",
    "AlarmKey",
    "AlarmState",
    "Reading",
    "Thresholds",
]
