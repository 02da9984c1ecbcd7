"""Simulated sessions: what they hold, their truth, and the paper's open-loop experiments.

Ground motion with a microseismic peak drives the IP legs' base, which the LVDTs (ring
relative to ground) also see directly; white LVDT readout noise is added to every
readout. Ambient sessions are in :mod:`.ambient`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import scipy.linalg as la
import scipy.signal as sig

from observer import FloatArray

from ..errors import RecordingError
from .plant import ACC_NAMES, INPUT_NAMES, OUTPUT_NAMES, Plant
from .timedomain import (
    accelerometer_noise,
    accelerometer_readout,
    band_noise,
    ground_motion,
    mm,
    n_samples,
    run_modal,
)

__all__ = [
    "DEMO_T0_NS",
    "Simulation",
    "mode_snr_db",
    "plant_truth",
    "simulate_experiment",
]


DEMO_T0_NS: Final = 1_767_261_600_000_000_000  # 2026-01-01T10:00:00Z


@dataclass(frozen=True)
class Simulation:
    """A simulated session: signals and their truth.

    Attributes
    ----------
    u : (3, N) array
        Virtual drives xCorr, zCorr, tyCorr (N, N, N m).
    y : (3, N) array
        Virtual readouts xLvdt, zLvdt, tyLvdt (m, m, rad).
    acc : (3, N) array or None
        Virtual accelerometer readouts xAcc, zAcc, tyAcc (m/s^2, m/s^2, rad/s^2), when
        simulated (``accelerometers=True``); written to ``/S/accelerometers``.
    sample_rate_hz : float
    t0_ns : int
        Time of the first sample, ns since the Unix epoch.
    truth : dict
        JSON-ready: plant modes, the scenario and its timeline.
    """

    u: FloatArray
    y: FloatArray
    sample_rate_hz: float
    t0_ns: int
    truth: dict[str, Any]
    excitation: str = "none"
    acc: FloatArray | None = None

    @property
    def duration_s(self) -> float:
        """Length, s."""
        return float(self.u.shape[1] / self.sample_rate_hz)

    def signals(self) -> dict[str, FloatArray]:
        """Return the signals by contract name, for :meth:`RecordingWriter.write_block`."""
        out = {n: self.u[i] for i, n in enumerate(INPUT_NAMES)}
        out.update({n: self.y[i] for i, n in enumerate(OUTPUT_NAMES)})
        if self.acc is not None:
            out.update({n: self.acc[i] for i, n in enumerate(ACC_NAMES)})
        return out


def plant_truth(plant: Plant) -> dict[str, Any]:
    """Return the plant's part of a truth file: seed, rate, names and analytic modes.

    A member of the plant family (``variation > 0``) also gives its variation and its
    drawn parameters.
    """
    out: dict[str, Any] = {
        "seed": plant.seed,
        "sample_rate_hz": plant.sample_rate_hz,
        "n_states": plant.n_states,
        "inputs": list(INPUT_NAMES),
        "outputs": list(OUTPUT_NAMES),
        "accelerometers": list(ACC_NAMES),
        "modes": plant.mode_table(),
    }
    if plant.variation > 0:
        out["variation"] = plant.variation
        out["parameters"] = dataclasses.asdict(plant.params)
    return out


def mode_snr_db(
    plant: Plant,
    drive: str,
    excitation_rms: float,
    band_hz: tuple[float, float] = (0.01, 5.0),
    *,
    seed: int = 0,
    noise_s: float = 600.0,
) -> FloatArray:
    """Per mode: how far its resonance stands above the noise in an experiment, dB.

    For mode ``i`` at ``f_i``: the excitation PSD times the squared single-mode response
    ``|c_i b_i| / (2 zeta_i w_i^2)`` (mass-normalised modal coordinates), over the PSD
    at ``f_i`` of an unexcited run (ground motion and LVDT noise, Welch), the best output.
    A mode more than 10 dB above the noise counts as excited (as in the shared bench).

    Returns
    -------
    (15,) array
    """
    j = INPUT_NAMES.index(drive)
    fs = plant.sample_rate_hz
    sos = sig.butter(4, band_hz, btype="bandpass", fs=fs, output="sos")
    ff = np.linspace(1e-4, fs / 2, 100_000)
    _, hb = sig.sosfreqz(sos, worN=ff, fs=fs)
    s_white = excitation_rms**2 / np.trapezoid(np.abs(hb) ** 2, ff)
    quiet = simulate_experiment(plant, drive, noise_s, seed=seed, excitation_rms=0.0, warmup_s=50)
    f_n, p_n = sig.welch(quiet.y, fs=fs, nperseg=min(quiet.y.shape[1], 8192), axis=1)
    _, Phi = la.eigh(plant.K, plant.M)
    nd = plant.M.shape[0]
    force = plant.M @ plant.B_c[nd:, j]  # generalized force per unit drive
    out = np.empty(len(plant.modes))
    for i, m in enumerate(plant.modes):
        w = 2 * math.pi * m.frequency_hz
        _, hu = sig.sosfreqz(sos, worN=[m.frequency_hz], fs=fs)
        su = s_white * abs(hu[0]) ** 2
        c = plant.C_y[:, :nd] @ Phi[:, i]
        b = Phi[:, i] @ force
        h = np.abs(c * b) / (2 * m.damping_ratio * w * w)
        noise = np.array([np.interp(m.frequency_hz, f_n, p_n[k]) for k in range(3)])
        out[i] = 10 * np.log10(np.max(su * h**2 / noise))
    return out


def simulate_experiment(
    plant: Plant,
    drive: str = "xCorr",
    duration_s: float = 1800.0,
    *,
    seed: int = 0,
    excitation_rms: float | None = None,
    band_hz: tuple[float, float] = (0.01, 5.0),
    warmup_s: float = 200.0,
    t0_ns: int = DEMO_T0_NS,
    with_snr: bool = False,
    accelerometers: bool = False,
) -> Simulation:
    """Simulate one of the paper's open-loop experiments.

    Band-limited white noise (4th-order Butterworth band-pass ``band_hz``) on one virtual
    drive, the other two at zero; ground motion and LVDT noise throughout.

    Parameters
    ----------
    plant : Plant
    drive : {"xCorr", "zCorr", "tyCorr"}
    duration_s : float
        Length of the record, s (1800 s in the paper).
    seed : int
    excitation_rms : float, optional
        RMS of the drive (N or N m); by default 0.1 N and 0.03 N m.
    band_hz : (float, float)
    warmup_s : float
        Simulated and dropped first, so the record starts in steady state.
    t0_ns : int
        Time of the first sample.
    with_snr : bool
        Put each mode's :func:`mode_snr_db` and ``excited`` flag in the truth.
    accelerometers : bool
        Also simulate the top-ring accelerometers (``Simulation.acc``); their noise has
        its own random stream, so the LVDT and coil signals are the same either way.

    Returns
    -------
    Simulation
    """
    if drive not in INPUT_NAMES:
        raise RecordingError(f"drive must be one of {', '.join(INPUT_NAMES)}, got {drive!r}")
    fs = plant.sample_rate_hz
    n = n_samples(duration_s, fs)
    warm = round(warmup_s * fs)
    rng = np.random.default_rng(seed)
    j = INPUT_NAMES.index(drive)
    level = excitation_rms if excitation_rms is not None else (0.03 if j == 2 else 0.1)
    u = np.zeros((3, n + warm))
    u[j] = level * band_noise(rng, n + warm, fs, band_hz)
    g = ground_motion(rng, n + warm, plant)
    x, _ = run_modal(plant.A_d, mm(plant.B_d, u) + mm(plant.G_d, g), np.zeros(plant.n_states))
    y = mm(plant.C_y, x) - mm(plant.S_g, g)
    y += plant.lvdt_noise[:, None] * rng.standard_normal(y.shape)
    acc = None
    if accelerometers:
        acc = accelerometer_readout(plant, x, u, g)
        acc += accelerometer_noise(np.random.default_rng((seed, 0xACC)), acc.shape[1], plant)
        acc = acc[:, warm:]
    snr = mode_snr_db(plant, drive, level, band_hz, seed=seed + 7919) if with_snr else None
    truth = {
        "kind": "experiment",
        "excitation": drive,
        "mode_snr_db": None if snr is None else [float(v) for v in snr],
        "excited": None if snr is None else [bool(v >= 10.0) for v in snr],
        "excitation_rms": level,
        "band_hz": list(band_hz),
        "seed": seed,
        "duration_s": n / fs,
        "plant": plant_truth(plant),
    }
    return Simulation(u[:, warm:], y[:, warm:], fs, t0_ns, truth, excitation=drive, acc=acc)
