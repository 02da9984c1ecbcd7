"""What happens during an ambient session: one frozen class per scenario.

A scenario says three things to :func:`~recordings.sim.sessions.simulate_ambient`: the
plant at each time (:meth:`Scenario.plant_key` changes when it must be rebuilt,
:meth:`Scenario.plant_at` rebuilds it), what goes wrong with a readout
(:meth:`Scenario.readout_fault`), and the timeline and truth written beside the recording.
Build one by class (``TemperatureDrift(temperature_k=4.4)``) or by name
(``scenario_named("dead_sensor", channel="xLvdt")``, what the CLI does).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from observer import FloatArray

from ..errors import RecordingError
from .plant import OUTPUT_NAMES, Plant

__all__ = [
    "SCENARIOS",
    "DampingChange",
    "DeadSensor",
    "FrequencyStep",
    "ReadoutFault",
    "Scenario",
    "SensorGainStep",
    "Stationary",
    "TemperatureDrift",
    "scenario_named",
]


@dataclass(frozen=True, eq=False)
class ReadoutFault:
    """One readout changed from sample ``k0`` on: times ``gain``, or replaced by ``values``.

    Attributes
    ----------
    channel : int
        Index of the readout (xLvdt, zLvdt, tyLvdt).
    k0 : int
        First sample affected (of the whole simulated run, warm-up included).
    gain : float
        Factor on the readout (0 for a dead sensor).
    values : (N - k0,) array or None
        What a dead sensor reads instead (its own noise).
    """

    channel: int
    k0: int
    gain: float
    values: FloatArray | None = None

    def apply(self, y: FloatArray) -> None:
        """Change the readouts ``y`` (3, N) in place."""
        if self.values is None:
            y[self.channel, self.k0 :] *= self.gain
        else:
            y[self.channel, self.k0 :] = self.values


@dataclass(frozen=True)
class Scenario:
    """Base of the scenarios: nothing changes (see :class:`Stationary`).

    Attributes
    ----------
    start_s : float
        When the change begins, s.
    """

    name: ClassVar[str] = "stationary"
    #: whether the plant changes during the session (rebuilt piecewise)
    varying: ClassVar[bool] = False

    start_s: float = 900.0

    def check(self, plant: Plant) -> None:
        """Raise :class:`RecordingError` if the scenario does not fit ``plant``."""

    def plant_key(self, t_s: float) -> tuple[float, ...]:
        """Return a value that changes exactly when the plant at ``t_s`` differs."""
        return ()

    def plant_at(self, plant: Plant, t_s: float) -> Plant:
        """Return the plant at time ``t_s`` of a session that starts with ``plant``."""
        return plant

    def readout_fault(
        self, t_s: FloatArray, plant: Plant, rng: np.random.Generator
    ) -> ReadoutFault | None:
        """Return the readout fault over the run's times ``t_s`` (draws from ``rng`` if any)."""
        return None

    def timeline(self, plant: Plant) -> list[dict[str, Any]]:
        """Return the session's events: ``{"t_s", "event"}``."""
        return []

    def truth(self) -> dict[str, Any]:
        """JSON-ready: the name and every parameter (an infinite time as ``None``)."""
        out: dict[str, Any] = {"name": self.name}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = None if isinstance(v, float) and math.isinf(v) else v
        return out


@dataclass(frozen=True)
class Stationary(Scenario):
    """Nothing changes."""

    name: ClassVar[str] = "stationary"


@dataclass(frozen=True)
class _Ramped(Scenario):
    """A plant change reached over ``ramp_s`` along a raised cosine (a step if 0)."""

    varying: ClassVar[bool] = True
    ramp_s: float = 2400.0

    def level(self, t_s: FloatArray) -> FloatArray:
        """Return the fraction (0..1) of the change reached at times ``t_s``."""
        if self.ramp_s <= 0:
            return (t_s >= self.start_s).astype(np.float64)
        x = np.clip((t_s - self.start_s) / self.ramp_s, 0.0, 1.0)
        return np.asarray(0.5 - 0.5 * np.cos(np.pi * x), dtype=np.float64)

    def _level_at(self, t_s: float) -> float:
        return float(self.level(np.array([max(t_s, 0.0)]))[0])

    def plant_key(self, t_s: float) -> tuple[float, ...]:
        """Return the change's level at ``t_s`` (the warm-up runs at the start's plant)."""
        return (self._level_at(t_s),)


@dataclass(frozen=True)
class TemperatureDrift(_Ramped):
    """The IP flex joints warm by ``temperature_k`` (K): the IP modes soften.

    With ``step_mode``, that plant mode's frequency is also multiplied by ``step_factor``
    from ``step_start_s`` to ``step_stop_s`` (the demo's early alarm).
    """

    name: ClassVar[str] = "temperature_drift"
    temperature_k: float = 3.0
    step_mode: int | None = None
    step_start_s: float = 0.0
    step_stop_s: float = math.inf
    step_factor: float = 1.0

    def check(self, plant: Plant) -> None:
        """Refuse an extra step of a mode the plant does not have."""
        if self.step_mode is not None and not 0 <= self.step_mode < len(plant.modes):
            raise RecordingError(
                f"scenario step_mode {self.step_mode} is not one of the plant's {len(plant.modes)}"
            )

    def _step_on(self, t_s: float) -> bool:
        return self.step_mode is not None and self.step_start_s <= t_s < self.step_stop_s

    def plant_key(self, t_s: float) -> tuple[float, ...]:
        """Return the drift's level and whether the extra step is on."""
        return (self._level_at(t_s), float(self._step_on(t_s)))

    def plant_at(self, plant: Plant, t_s: float) -> Plant:
        """Return the plant at the temperature reached by ``t_s``, with the extra step if on."""
        extra = np.ones(len(plant.modes))
        if self._step_on(t_s) and self.step_mode is not None:
            extra[self.step_mode] = self.step_factor
        return plant.rebuilt(
            ip_temperature_k=plant.ip_temperature_k + self._level_at(t_s) * self.temperature_k,
            frequency_scale=extra,
        )

    def timeline(self, plant: Plant) -> list[dict[str, Any]]:
        """Return the onset and end of the warming, and the extra step."""
        out: list[dict[str, Any]] = [
            {
                "t_s": self.start_s,
                "event": f"IP temperature starts rising by {self.temperature_k} K",
            },
            {"t_s": self.start_s + self.ramp_s, "event": "IP temperature settled"},
        ]
        if self.step_mode is not None:
            name = plant.modes[self.step_mode].name
            out.append(
                {"t_s": self.step_start_s, "event": f"{name} frequency x{self.step_factor:g}"}
            )
            if math.isfinite(self.step_stop_s):
                out.append({"t_s": self.step_stop_s, "event": f"{name} frequency back"})
        return out


@dataclass(frozen=True)
class DampingChange(_Ramped):
    """The IP modes' damping ratios become ``damping_factor`` times their value."""

    name: ClassVar[str] = "damping_change"
    damping_factor: float = 0.4

    def plant_at(self, plant: Plant, t_s: float) -> Plant:
        """Return the plant with the IP damping reached by ``t_s``."""
        scale = np.ones(len(plant.modes))
        ip_modes = [m.index for m in plant.modes if m.name.startswith("IP-")]
        scale[ip_modes] = 1.0 + self._level_at(t_s) * (self.damping_factor - 1.0)
        return plant.rebuilt(damping_scale=scale)

    def timeline(self, plant: Plant) -> list[dict[str, Any]]:
        """Return the onset and end of the change."""
        return [
            {"t_s": self.start_s, "event": f"IP damping starts changing x{self.damping_factor:g}"},
            {"t_s": self.start_s + self.ramp_s, "event": "IP damping settled"},
        ]


@dataclass(frozen=True)
class FrequencyStep(_Ramped):
    """Plant mode ``mode``'s frequency times ``frequency_factor``, its shape kept."""

    name: ClassVar[str] = "frequency_step"
    mode: int = 3
    frequency_factor: float = 1.01

    def check(self, plant: Plant) -> None:
        """Refuse a mode the plant does not have."""
        if not 0 <= self.mode < len(plant.modes):
            raise RecordingError(
                f"scenario mode {self.mode} is not one of the plant's {len(plant.modes)}"
            )

    def plant_at(self, plant: Plant, t_s: float) -> Plant:
        """Return the plant with the mode's frequency reached by ``t_s``."""
        fscale = np.ones(len(plant.modes))
        fscale[self.mode] = 1.0 + self._level_at(t_s) * (self.frequency_factor - 1.0)
        return plant.rebuilt(frequency_scale=fscale)

    def timeline(self, plant: Plant) -> list[dict[str, Any]]:
        """Return the onset and end of the change."""
        return [
            {
                "t_s": self.start_s,
                "event": f"mode {self.mode} frequency starts changing x{self.frequency_factor:g}",
            },
            {"t_s": self.start_s + self.ramp_s, "event": "mode frequency settled"},
        ]


@dataclass(frozen=True)
class _SensorFault(Scenario):
    channel: str = "zLvdt"

    def __post_init__(self) -> None:
        if self.channel not in OUTPUT_NAMES:
            raise RecordingError(f"scenario channel must be one of {OUTPUT_NAMES}")

    @property
    def channel_index(self) -> int:
        """Return the index of the affected readout."""
        return OUTPUT_NAMES.index(self.channel)


@dataclass(frozen=True)
class SensorGainStep(_SensorFault):
    """One LVDT's gain (its noise included) steps by ``gain_factor`` at ``start_s``."""

    name: ClassVar[str] = "sensor_gain_step"
    gain_factor: float = 1.1

    def readout_fault(
        self, t_s: FloatArray, plant: Plant, rng: np.random.Generator
    ) -> ReadoutFault | None:
        """Return the readout times ``gain_factor`` from ``start_s`` on."""
        k0 = int(np.searchsorted(t_s, self.start_s, side="left"))
        return ReadoutFault(self.channel_index, k0, self.gain_factor)

    def timeline(self, plant: Plant) -> list[dict[str, Any]]:
        """Return the step."""
        return [{"t_s": self.start_s, "event": f"{self.channel} gain x{self.gain_factor:g}"}]


@dataclass(frozen=True)
class DeadSensor(_SensorFault):
    """One LVDT reads only its own noise from ``start_s`` on."""

    name: ClassVar[str] = "dead_sensor"

    def readout_fault(
        self, t_s: FloatArray, plant: Plant, rng: np.random.Generator
    ) -> ReadoutFault | None:
        """Return the readout replaced by fresh noise of the LVDT's level from ``start_s`` on."""
        k0 = int(np.searchsorted(t_s, self.start_s, side="left"))
        ch = self.channel_index
        values = plant.lvdt_noise[ch] * rng.standard_normal(t_s.size - k0)
        return ReadoutFault(ch, k0, 0.0, np.asarray(values, dtype=np.float64))

    def timeline(self, plant: Plant) -> list[dict[str, Any]]:
        """Return the failure."""
        return [{"t_s": self.start_s, "event": f"{self.channel} dead (reads noise)"}]


SCENARIOS: dict[str, type[Scenario]] = {
    c.name: c
    for c in (
        Stationary,
        TemperatureDrift,
        DampingChange,
        SensorGainStep,
        DeadSensor,
        FrequencyStep,
    )
}


def scenario_named(name: str, **params: Any) -> Scenario:
    """Build the scenario called ``name`` (a key of :data:`SCENARIOS`) with ``params``."""
    cls = SCENARIOS.get(name)
    if cls is None:
        raise RecordingError(f"unknown scenario {name!r} (one of {', '.join(SCENARIOS)})")
    try:
        return cls(**params)
    except TypeError as exc:
        fields = ", ".join(f.name for f in dataclasses.fields(cls))
        raise RecordingError(f"scenario {name!r} takes {fields}: {exc}") from None
