"""The readout-fault detector: a dead, saturated or stepping sensor invalidates the observer.

The pipeline's :class:`~server.services.sensor_check.SensorCheck` names the faulty output
channels of each block; :class:`SensorDetector` turns them into an ``INVALID`` alarm of
the session's observer health (key ``("*", None, "observer_health")``: a readout feeds
every model of the session) and remembers when a fault was last seen, so that the engine
gates every frequency and damping estimate whose window holds faulty data
(:meth:`SensorDetector.contaminated`): a drift alarm must never blame the suspension for
its readout.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from .lifecycle import Reading

__all__ = ["SENSOR_HOLD_S", "SensorDetector"]

#: On and off delay of the readout-fault alarm, s: the check already keeps a fault for a
#: minute (:attr:`SensorCheck.memory_s`), so the alarm needs no long hold of its own.
SENSOR_HOLD_S = 10.0


@dataclass
class SensorDetector:
    """Readout faults of one session: the alarm reading, and which estimates they spoil."""

    last_fault_s: float = -math.inf

    def observe(self, t_s: float, faults: Sequence[tuple[str, str]]) -> Reading:
        """Read one block's faulty channels ``(channel, reason)`` (empty: all sound)."""
        if faults:
            self.last_fault_s = max(self.last_fault_s, t_s)
        names = ", ".join(c for c, _ in faults)
        why = "; ".join(f"{c}: {r}" for c, r in faults)
        return Reading(
            score=math.inf if faults else 0.0,
            set_at=0.5,
            clear_at=0.5,
            severity="INVALID",
            value=float(len(faults)),
            reference=0.0,
            message=(
                f"observer input invalid: {names} faulty ({why}); frequency and damping "
                "alarms are suspended for the windows holding it"
                if faults
                else "every readout sound again"
            ),
            hold_s=SENSOR_HOLD_S,
        )

    def contaminated(self, t_s: float, window_s: float) -> bool:
        """Whether an estimate at ``t_s`` from the last ``window_s`` holds faulty data."""
        w = window_s if math.isfinite(window_s) and window_s > 0 else 0.0
        return t_s - w <= self.last_fault_s
