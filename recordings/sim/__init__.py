"""The plant simulator: a Virgo superattenuator, its sessions and the demo set.

- :mod:`.mechanics`: mass, stiffness, modes and damping of the 15 degrees of freedom;
- :mod:`.plant`: the state space and its zero-order hold (:func:`superattenuator_plant`);
- :mod:`.timedomain`: the modal recursion, the drives and the ground motion;
- :mod:`.scenarios`: one frozen class per ambient scenario;
- :mod:`.family`: the plant family (``superattenuator_plant(seed, variation=1)``);
- :mod:`.loops`: the IP's velocity-damping loops, their design and closed-loop modes;
- :mod:`.sessions`: what a simulation holds, and :func:`simulate_experiment`;
- :mod:`.ambient`: :func:`simulate_ambient`, loops open or closed;
- :mod:`.demo`: writing simulations and the demo set to recordings with their truth.
"""

from .ambient import simulate_ambient
from .demo import DemoSet, write_demo, write_simulation
from .family import family_parameters
from .loops import DampingLoops, closed_loop_modes, damping_loops
from .mechanics import PlantParameters, chain_matrices
from .plant import INPUT_NAMES, OUTPUT_NAMES, Plant, PlantMode, superattenuator_plant
from .scenarios import (
    SCENARIOS,
    DampingChange,
    DeadSensor,
    FrequencyStep,
    Scenario,
    SensorGainStep,
    Stationary,
    TemperatureDrift,
    scenario_named,
)
from .sessions import DEMO_T0_NS, Simulation, mode_snr_db, simulate_experiment

__all__ = [
    "DEMO_T0_NS",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "SCENARIOS",
    "DampingChange",
    "DampingLoops",
    "DeadSensor",
    "DemoSet",
    "FrequencyStep",
    "Plant",
    "PlantMode",
    "PlantParameters",
    "Scenario",
    "SensorGainStep",
    "Simulation",
    "Stationary",
    "TemperatureDrift",
    "chain_matrices",
    "closed_loop_modes",
    "damping_loops",
    "family_parameters",
    "mode_snr_db",
    "scenario_named",
    "simulate_ambient",
    "simulate_experiment",
    "superattenuator_plant",
    "write_demo",
    "write_simulation",
]
