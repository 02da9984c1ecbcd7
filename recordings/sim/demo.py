"""Simulations to files: one recording with its truth, and the demo set."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..errors import RecordingError
from ..writer import RecordingWriter
from .ambient import simulate_ambient
from .plant import INPUT_NAMES, Plant, superattenuator_plant
from .scenarios import TemperatureDrift
from .sessions import DEMO_T0_NS, Simulation, plant_truth, simulate_experiment

__all__ = ["DemoSet", "write_demo", "write_simulation"]


def write_simulation(
    sim: Simulation,
    path: str | Path,
    *,
    suspension: str = "WE",
    description: str = "",
    chunk_duration_s: float = 1.0,
) -> tuple[Path, Path]:
    """Write a simulation as a recording plus its truth beside it (``NAME.truth.json``).

    Returns
    -------
    (recording path, truth path)
    """
    p = Path(path)
    truth_path = p.with_name(p.stem + ".truth.json")
    meta = {"excitation": sim.excitation, "description": description or "simulated"}
    with RecordingWriter(
        p,
        suspension=suspension,
        sample_rate_hz=sim.sample_rate_hz,
        metadata=meta,
        chunk_duration_s=chunk_duration_s,
    ) as w:
        w.write_block(sim.t0_ns, sim.signals())
    truth = {**sim.truth, "suspension": suspension, "recording": p.name}
    truth_path.write_text(json.dumps(truth, indent=1) + "\n")
    return p, truth_path


@dataclass(frozen=True)
class DemoSet:
    """The demo files: three excitation recordings, one ambient session, their truth."""

    experiments: dict[str, Path]
    ambient: Path
    truth: dict[str, Path]
    plant_truth: Path

    def all_recordings(self) -> list[Path]:
        """Return every recording path."""
        return [*self.experiments.values(), self.ambient]


def write_demo(
    out_dir: str | Path,
    *,
    seed: int = 0,
    experiment_s: float = 1800.0,
    ambient_s: float = 7200.0,
    suspension: str = "WE",
    progress: Callable[[float], None] | None = None,
    drift_k: float = 3.0,
    drift_ramp_s: float = 2400.0,
    drift_start_s: float = 900.0,
    step_mode: int | None = None,
    step_start_s: float = 0.0,
    step_stop_s: float = math.inf,
    step_factor: float = 1.0,
    parts: str = "all",
    variation: float = 0.0,
) -> DemoSet:
    """Write the demo set: the paper's three 1800 s experiments and a drifting ambient session.

    Files (for ``suspension`` WE): ``WE_exc_xCorr.mcap``, ``WE_exc_zCorr.mcap``,
    ``WE_exc_tyCorr.mcap`` and ``WE_ambient_temperature_drift.mcap``, each with
    ``.truth.json`` beside it, and ``WE_plant.truth.json`` (the plant's analytic modes). The
    plant is :func:`superattenuator_plant` with ``seed`` and ``variation`` (0: the nominal
    plant of the seed; 1: the seed's member of the simulator's family, as a second
    suspension of the paper, WI beside WE, differs from the first), the loops open.

    Parameters
    ----------
    out_dir : str or Path
        Created if needed.
    seed : int
    experiment_s, ambient_s : float
        Lengths, s.
    suspension : str
    progress : callable, optional
        Called with the fraction done (0..1) after each file.
    drift_k, drift_ramp_s, drift_start_s : float
        The ambient session's IP temperature rise (K), its duration (s, capped at a
        third of the session) and its start (s, capped at an eighth of the session).
    step_mode, step_start_s, step_stop_s, step_factor
        An optional extra frequency step of one plant mode in the ambient session
        (:class:`TemperatureDrift`).
    parts : {"all", "experiments", "ambient"}
        Write only the excitations or only the ambient session (the same files as
        ``"all"``, so two processes can write them side by side); the returned paths of
        the part not written are where ``"all"`` puts them.
    variation : float
        In [0, 1]: how far the plant lies from the nominal one (:mod:`.family`).
    """
    if parts not in ("all", "experiments", "ambient"):
        raise RecordingError(f"parts must be all, experiments or ambient, not {parts!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plant = superattenuator_plant(seed, variation=variation)
    truth: dict[str, Path] = {}
    experiments = _write_experiments(
        out, plant, seed, experiment_s, ambient_s, suspension, progress, truth, parts != "ambient"
    )
    t0 = DEMO_T0_NS + 3 * round((experiment_s + 600) * 1e9)
    plant_path = out / f"{suspension}_plant.truth.json"
    amb_path = out / f"{suspension}_ambient_temperature_drift.mcap"
    if parts == "experiments":
        return DemoSet(experiments, amb_path, truth, plant_path)
    truth[amb_path.name] = _write_ambient(
        amb_path,
        plant,
        seed,
        ambient_s,
        suspension,
        TemperatureDrift(
            start_s=min(drift_start_s, ambient_s / 8),
            ramp_s=min(drift_ramp_s, ambient_s / 3),
            temperature_k=drift_k,
            step_mode=step_mode,
            step_start_s=step_start_s,
            step_stop_s=step_stop_s,
            step_factor=step_factor,
        ),
        t0,
    )
    plant_path.write_text(json.dumps(plant_truth(plant), indent=1) + "\n")
    if progress is not None:
        progress(1.0)
    return DemoSet(experiments, amb_path, truth, plant_path)


def _write_experiments(
    out: Path,
    plant: Plant,
    seed: int,
    experiment_s: float,
    ambient_s: float,
    suspension: str,
    progress: Callable[[float], None] | None,
    truth: dict[str, Path],
    write: bool,
) -> dict[str, Path]:
    """Write (if ``write``) the three excitations, 600 s apart; return their paths."""
    experiments: dict[str, Path] = {}
    t0 = DEMO_T0_NS
    for j, drive in enumerate(INPUT_NAMES):
        experiments[drive] = out / f"{suspension}_exc_{drive}.mcap"
        if write:
            sim = simulate_experiment(
                plant, drive, experiment_s, seed=seed * 100 + 1 + j, t0_ns=t0, with_snr=True
            )
            _, tr = write_simulation(
                sim,
                experiments[drive],
                suspension=suspension,
                description=f"open-loop excitation of {drive}, band-limited white noise",
                chunk_duration_s=10.0,
            )
            truth[experiments[drive].name] = tr
            if progress is not None:
                progress((j + 1) * experiment_s / (3 * experiment_s + ambient_s))
        t0 += round((experiment_s + 600) * 1e9)
    return experiments


def _write_ambient(
    path: Path,
    plant: Plant,
    seed: int,
    ambient_s: float,
    suspension: str,
    scenario: TemperatureDrift,
    t0_ns: int,
) -> Path:
    """Write the demo's ambient session (calibration drive 0.02 N); return its truth."""
    sim = simulate_ambient(
        plant, ambient_s, scenario=scenario, seed=seed * 100 + 10, excitation_rms=0.02, t0_ns=t0_ns
    )
    _, tr = write_simulation(
        sim,
        path,
        suspension=suspension,
        description="ambient monitoring, IP temperature drift",
        chunk_duration_s=10.0,
    )
    return tr
