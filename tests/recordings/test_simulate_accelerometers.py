"""The simulator's top-ring accelerometers against physics: ``x'' + g theta``, 1/f noise."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as sig

from observer import bode_matrix
from recordings import open_recording
from recordings.sim import (
    PlantParameters,
    simulate_ambient,
    simulate_experiment,
    superattenuator_plant,
    write_simulation,
)
from recordings.sim.mechanics import G_MS2
from recordings.sim.timedomain import accelerometer_noise


def _ideal_params(**kw: float) -> PlantParameters:
    """No calibration errors: the virtual accelerometers and LVDTs read the ring itself."""
    pr = dataclasses.replace(
        PlantParameters(), calibration_gain_error=0.0, calibration_angle_error_rad=0.0
    )
    return dataclasses.replace(pr, **kw)  # type: ignore[arg-type]


def test_acc_over_lvdt_is_minus_w2_plus_tilt_above_the_ip_modes() -> None:
    """Well above the IP modes the accelerometer/LVDT transfer is ``-w^2`` plus the tilt.

    The discrete models (zero-order hold) against the continuous ``-w^2 + g kappa / L``:
    the sampled acceleration of the held drive leads the displacement by less than a
    sample, so the magnitude is compared, and the phase bounded by ``w T``.
    """
    pr = _ideal_params()
    plant = superattenuator_plant(0, params=pr)
    # IP modes at 0.04-0.09 Hz; between the chain's antiresonances (the LVDT response's
    # zeros, where the discrete ratio is ill-conditioned) and well below Nyquist
    f = np.array([0.8, 1.0, 1.5, 2.0, 3.0, 4.0])
    Hl = bode_matrix(plant.state_space(), f)
    Ha = bode_matrix(plant.accelerometer_state_space(), f)
    tilt = G_MS2 * pr.ring_tilt_per_leg_tilt / pr.ip_leg_length_m
    w = 2 * np.pi * f
    for k in range(f.size):
        R = Ha[:, :, k] @ np.linalg.inv(Hl[:, :, k])
        expect = np.array([-(w[k] ** 2) + tilt, -(w[k] ** 2) + tilt, -(w[k] ** 2)])
        np.testing.assert_allclose(np.abs(np.diag(R)), np.abs(expect), rtol=0.015)
        phase = np.angle(-np.diag(R))  # the sampled acceleration leads, within a sample
        assert np.all((phase > -0.005) & (phase < w[k] * plant.dt_s)), phase
        off = R - np.diag(np.diag(R))
        assert np.max(np.abs(off)) < 1e-3 * w[k] ** 2  # ideal sensors: no cross terms


def test_tilt_term_dominates_the_acceleration_at_low_frequency() -> None:
    """At DC a ring displaced by the drive reads only the tilt: ``g kappa / L`` times x."""
    pr = _ideal_params(ring_tilt_per_leg_tilt=0.05)
    plant = superattenuator_plant(0, params=pr)
    f = np.array([1e-4])
    R = bode_matrix(plant.accelerometer_state_space(), f)[:, :, 0] @ np.linalg.inv(
        bode_matrix(plant.state_space(), f)[:, :, 0]
    )
    tilt = G_MS2 * 0.05 / pr.ip_leg_length_m
    np.testing.assert_allclose(R.real[0, 0], tilt - (2 * np.pi * 1e-4) ** 2, rtol=1e-3)
    np.testing.assert_allclose(R.real[1, 1], tilt - (2 * np.pi * 1e-4) ** 2, rtol=1e-3)
    assert abs(R[2, 2]) < 1e-3 * tilt  # yaw has no tilt term


def test_time_domain_acceleration_is_the_second_difference_of_the_ring() -> None:
    """Noise-free, no ground: xAcc equals d2/dt2 of xLvdt plus the tilt term, sample by sample."""
    pr = _ideal_params(
        lvdt_noise_m=0.0,
        lvdt_noise_rad=0.0,
        ground_microseism_m=0.0,
        ground_yaw_rad=0.0,
        acc_noise_asd_ms2=0.0,
        acc_noise_asd_rads2=0.0,
    )
    plant = superattenuator_plant(0, params=pr)
    sim = simulate_experiment(
        plant, "xCorr", 300.0, seed=3, band_hz=(0.01, 1.0), accelerometers=True, warmup_s=50
    )
    assert sim.acc is not None
    fs = plant.sample_rate_hz
    x = sim.y[0]
    d2 = (x[2:] - 2 * x[1:-1] + x[:-2]) * fs**2
    tilt = G_MS2 * pr.ring_tilt_per_leg_tilt / pr.ip_leg_length_m
    # the second difference is centred half a sample late against the sampled acceleration
    # of the held drive: compare both through the same 0.5 Hz low-pass
    sos = sig.butter(4, 0.5, fs=fs, output="sos")
    a = sig.sosfiltfilt(sos, sim.acc[0, 1:-1] - tilt * x[1:-1])
    b = sig.sosfiltfilt(sos, d2)
    err = np.std(a[500:-500] - b[500:-500]) / np.std(b[500:-500])
    assert err < 0.02


def test_accelerometer_noise_has_a_white_floor_and_a_one_over_f_rise() -> None:
    plant = superattenuator_plant(0)
    fs = plant.sample_rate_hz
    n = int(8000 * fs)
    noise = accelerometer_noise(np.random.default_rng(5), n, plant)
    f, p = sig.welch(noise[0], fs=fs, nperseg=2**17)
    asd = np.sqrt(p)
    a0 = plant.acc_noise_asd[0]
    fc = plant.params.acc_noise_corner_hz

    def at(fx: float) -> float:
        sel = (f > fx / 1.2) & (f < fx * 1.2)
        return float(np.sqrt(np.mean(asd[sel] ** 2)))

    for fx in (0.01, 0.03, 1.0, 10.0):
        expect = a0 * math.sqrt(1 + (fc / fx) ** 2)
        assert at(fx) == pytest.approx(expect, rel=0.15), fx
    assert at(0.01) / at(1.0) > 8  # rises as 1/f below the corner
    assert np.isfinite(noise).all()


def test_lvdt_and_coils_unchanged_by_asking_for_accelerometers(tmp_path: Path) -> None:
    """The accelerometers draw their own randoms: the other signals stay bit for bit."""
    plant = superattenuator_plant(0)
    a = simulate_experiment(plant, "zCorr", 120.0, seed=4, warmup_s=20)
    b = simulate_experiment(plant, "zCorr", 120.0, seed=4, warmup_s=20, accelerometers=True)
    np.testing.assert_array_equal(a.y, b.y)
    np.testing.assert_array_equal(a.u, b.u)
    assert a.acc is None
    assert b.acc is not None
    path, _ = write_simulation(b, tmp_path / "acc.mcap")
    with open_recording(path) as rec:
        assert {"xAcc", "zAcc", "tyAcc"} <= set(rec.signals)
        _, data = rec.read(["xAcc", "tyAcc"])
    np.testing.assert_allclose(data, b.acc[[0, 2]], rtol=1e-12)


@pytest.mark.parametrize("loops", ["open", "closed"])
def test_ambient_sessions_write_accelerometers_too(loops: str) -> None:
    """Ambient, loops open or closed: the same LVDTs, and accelerometers that see the ring.

    (In the microseism band the LVDTs read mostly the ground, ring minus ground above the
    IP's resonance, and the accelerometers the isolated ring: the two are not coherent
    there, as on the real suspension.)
    """
    plant = superattenuator_plant(0)
    a = simulate_ambient(plant, 200.0, seed=2, loops=loops, warmup_s=50, excitation_rms=0.02)
    b = simulate_ambient(
        plant, 200.0, seed=2, loops=loops, warmup_s=50, excitation_rms=0.02, accelerometers=True
    )
    np.testing.assert_array_equal(a.y, b.y)
    np.testing.assert_array_equal(a.u, b.u)
    assert b.acc is not None
    assert b.acc.shape == b.y.shape
    assert set(b.signals()) >= {"xAcc", "zAcc", "tyAcc", "xLvdt"}
    assert np.isfinite(b.acc).all()
    floor = accelerometer_noise(np.random.default_rng(0), b.acc.shape[1], plant).std(axis=1)
    assert np.all(b.acc.std(axis=1) > 3 * floor)  # the ring's motion, well above the noise
