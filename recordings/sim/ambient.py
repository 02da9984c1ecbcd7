"""Ambient monitoring sessions, loops open or closed, stationary or with a scenario.

Time-varying scenarios re-discretise the plant piecewise (the state is carried exactly
across the pieces), so the truth's mode table at each piece is the plant that produced
those samples. With the damping loops closed (:mod:`.loops`) each piece runs the closed
loop over ``[plant state, controller state]``, driven by the calibration drive, the ground
and the LVDT noise; a readout fault (a gain step, a dead LVDT) acts inside the loop, and
the recorded coil signals are the loops' corrections (plus the calibration drive).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np

from observer import FloatArray

from ..errors import RecordingError
from .loops import DampingLoops, closed_loop_modes, closed_loop_system, damping_loops
from .plant import Plant
from .scenarios import ReadoutFault, Scenario, scenario_named
from .sessions import DEMO_T0_NS, Simulation, plant_truth
from .timedomain import accelerometer_noise, band_noise, ground_motion, mm, n_samples, run_modal

__all__ = ["simulate_ambient"]


@dataclass(frozen=True, eq=False)
class _Drive:
    """Everything that drives the run (warm-up included), drawn before it."""

    t_s: FloatArray  # (N,) session time, negative in the warm-up
    r: FloatArray  # (3, N) calibration drive
    g: FloatArray  # (3, N) ground
    noise: FloatArray  # (3, N) LVDT noise
    fault: ReadoutFault | None
    warm: int


def _loops(plant: Plant, loops: DampingLoops | str | None) -> DampingLoops | None:
    if loops is None or loops == "open":
        return None
    if loops == "closed":
        return damping_loops(plant)
    if isinstance(loops, DampingLoops):
        return loops
    raise RecordingError(f"loops must be 'open', 'closed' or DampingLoops, got {loops!r}")


def _track(t_s: float, plant: Plant, loops: DampingLoops | None) -> dict[str, Any]:
    out: dict[str, Any] = {
        "t_s": max(0.0, t_s),
        "frequency_hz": [m.frequency_hz for m in plant.modes],
        "damping_ratio": [m.damping_ratio for m in plant.modes],
    }
    if loops is not None:
        cl = closed_loop_modes(plant, loops)
        out["operated"] = {
            "frequency_hz": [f for f, _ in cl],
            "damping_ratio": [z for _, z in cl],
        }
    return out


def _loop_noise(d: _Drive) -> FloatArray:
    """Return the noise the loop sees: the LVDTs' own, the fault applied to it."""
    f = d.fault
    if f is None:
        return d.noise
    noise = d.noise.copy()
    if f.values is None:
        noise[f.channel, f.k0 :] *= f.gain
    else:
        noise[f.channel, f.k0 :] = f.values
    return noise


def _readout_gain(d: _Drive, a: int) -> FloatArray:
    """Return the readouts' gains from sample ``a`` on (0 for a dead LVDT)."""
    gain = np.ones(3)
    if d.fault is not None and a >= d.fault.k0:
        gain[d.fault.channel] = d.fault.gain
    return gain


def _run(
    plant: Plant, sc: Scenario, d: _Drive, seg: int, loops: DampingLoops | None
) -> tuple[FloatArray, FloatArray, list[dict[str, Any]], FloatArray]:
    """Run the pieces: readouts before noise, corrections' states, tracks, accelerometers.

    The accelerometers' readouts are before noise and without the drives' feedthrough
    (the corrections are known only after the run).
    """
    total = d.t_s.size
    cuts = set(range(0, total, seg))
    if loops is not None and d.fault is not None and 0 < d.fault.k0 < total:
        cuts.add(d.fault.k0)  # the fault changes the closed loop itself
    edges = [*sorted(cuts), total]
    y = np.empty((3, total))
    xk = np.zeros((3, total))
    acc = np.empty((3, total))
    state = np.zeros(plant.n_states + (3 if loops is not None else 0))
    tracks: list[dict[str, Any]] = []
    current, key, system, system_for = plant, None, None, None
    noise = _loop_noise(d) if loops is not None else d.noise
    for a, b in itertools.pairwise(edges):
        changed = a == 0
        if sc.varying:
            new_key = sc.plant_key(float(d.t_s[a]))
            changed = new_key != key
            if changed:
                current, key = sc.plant_at(plant, float(d.t_s[a])), new_key
        if (d.t_s[a] >= 0 or b > d.warm) and (not tracks or changed):
            tracks.append(_track(float(d.t_s[a]), current, loops))
        g = d.g[:, a:b]
        if loops is None:
            w = mm(current.B_d, d.r[:, a:b]) + mm(current.G_d, g)
            xs, state = run_modal(current.A_d, w, state)
        else:
            gain = _readout_gain(d, a)
            if system is None or system_for != (id(current), tuple(gain)):
                system = closed_loop_system(current, loops, gain)
                system_for = (id(current), tuple(gain))
            A_cl, B_cl = system
            zs, state = run_modal(A_cl, mm(B_cl, np.vstack([d.r[:, a:b], g, noise[:, a:b]])), state)
            xs, xk[:, a:b] = zs[: plant.n_states], zs[plant.n_states :]
        y[:, a:b] = mm(current.C_y, xs) - mm(current.S_g, g)
        acc[:, a:b] = mm(current.C_acc, xs) + mm(current.G_acc, g)
    return y, xk, tracks, acc


def simulate_ambient(
    plant: Plant,
    duration_s: float = 7200.0,
    *,
    scenario: Scenario | str = "stationary",
    seed: int = 0,
    excitation_rms: float = 0.0,
    segment_s: float = 30.0,
    warmup_s: float = 200.0,
    t0_ns: int = DEMO_T0_NS,
    loops: DampingLoops | str | None = None,
    accelerometers: bool = False,
) -> Simulation:
    """Simulate an ambient monitoring session, stationary or with a scenario.

    The time-varying plant is rebuilt and re-discretised every ``segment_s`` (piecewise
    constant, exact within each piece; the state is carried across), so the truth's mode
    table at each segment is the plant that produced those samples.

    Parameters
    ----------
    plant : Plant
        The plant at the session's start (its seed and parameters are reused).
    duration_s : float
    scenario : Scenario or str
        A scenario, or the name of one with its default parameters (:data:`SCENARIOS`).
    seed : int
    excitation_rms : float
        Optional low-level white calibration drive on all three virtual drives (N, N m),
        so that measured transfer functions exist; 0 for pure ambient.
    segment_s : float
        Length of the piecewise-constant pieces of a time-varying plant, s.
    loops : {"open", "closed"} or DampingLoops, optional
        Open (the default, as the paper's experiments) or closed: the IP's velocity
        damping loops, designed for ``plant`` by :func:`damping_loops` with ``"closed"``
        and kept as designed while a scenario changes the plant. The recorded coil
        signals are then the loops' corrections plus the calibration drive.
    accelerometers : bool
        Also simulate the top-ring accelerometers (``Simulation.acc``, their own random
        stream: the other signals are the same either way).

    Returns
    -------
    Simulation
        Its truth has the scenario, its timeline (events) and ``tracks``: every segment's
        start time and mode frequencies and damping ratios (and, loops closed, the modes
        as operated: ``operated``, from the closed-loop poles), and ``loops``.
    """
    sc = scenario_named(scenario) if isinstance(scenario, str) else scenario
    closed = _loops(plant, loops)
    fs = plant.sample_rate_hz
    n = n_samples(duration_s, fs)
    warm = round(warmup_s * fs)
    rng = np.random.default_rng(seed)
    total = n + warm
    r = np.zeros((3, total))
    for j in range(3 if excitation_rms > 0 else 0):
        r[j] = excitation_rms * (0.3 if j == 2 else 1.0) * band_noise(rng, total, fs, (0.01, 5.0))
    g = ground_motion(rng, total, plant)
    t_s = (np.arange(total) - warm) / fs
    sc.check(plant)
    noise = plant.lvdt_noise[:, None] * rng.standard_normal((3, total))
    drive = _Drive(t_s, r, g, noise, sc.readout_fault(t_s, plant, rng), warm)
    seg = max(1, round(segment_s * fs)) if sc.varying else total
    y, xk, tracks, acc = _run(plant, sc, drive, seg, closed)
    y += noise
    if drive.fault is not None:
        drive.fault.apply(y)
    u = r
    if closed is not None:
        _, _, C_k, D_k = closed.state_space()
        u = r + mm(C_k, xk) + mm(D_k, y)
    acc_out = None
    if accelerometers:
        acc += mm(plant.D_acc, u) + accelerometer_noise(
            np.random.default_rng((seed, 0xACC)), total, plant
        )
        acc_out = acc[:, warm:]
    truth = {
        "kind": "ambient",
        "excitation": "none" if excitation_rms <= 0 else "calibration",
        "excitation_rms": excitation_rms,
        "seed": seed,
        "duration_s": n / fs,
        "scenario": sc.truth(),
        "timeline": sc.timeline(plant),
        "tracks": tracks,
        "plant": plant_truth(plant),
        **({} if closed is None else {"loops": closed.truth()}),
    }
    return Simulation(u[:, warm:], y[:, warm:], fs, t0_ns, truth, excitation="none", acc=acc_out)
