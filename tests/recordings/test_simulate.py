"""The plant simulator: its modes against its own eigen-analysis and against physics."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as la
import scipy.signal as sig
from plants import match_nearest
from scipy.optimize import linear_sum_assignment

import observer
from recordings import (
    open_recording,
    simulate_ambient,
    simulate_experiment,
    superattenuator_plant,
    write_demo,
)
from recordings.sim import chain_matrices, scenario_named, write_simulation
from recordings.sim.timedomain import run_modal

G = 9.81


@pytest.fixture(scope="module")
def plant():  # type: ignore[no-untyped-def]
    return superattenuator_plant(0)


def test_single_pendulum_is_sqrt_g_over_l() -> None:
    M, K = chain_matrices([7.0], [0.8])
    w2 = la.eigh(K, M, eigvals_only=True)
    assert math.sqrt(w2[0]) == pytest.approx(math.sqrt(G / 0.8), rel=1e-12)


def test_double_pendulum_known_answer() -> None:
    """Equal masses and lengths: w^2 = (g / l) (2 -+ sqrt 2) (Goldstein, Classical Mechanics)."""
    M, K = chain_matrices([3.0, 3.0], [0.5, 0.5])
    w2 = np.sort(la.eigh(K, M, eigvals_only=True))
    np.testing.assert_allclose(w2, G / 0.5 * np.array([2 - math.sqrt(2), 2 + math.sqrt(2)]))


def test_plant_has_fifteen_modes_in_band(plant) -> None:  # type: ignore[no-untyped-def]
    assert plant.n_states == 30
    f = np.array([m.frequency_hz for m in plant.modes])
    assert f.size == 15
    assert np.all(np.diff(f) > 0)
    assert f.min() > 0.01
    assert f.max() < 2.6
    names = [m.name for m in plant.modes]
    assert {"IP-x", "IP-z", "IP-ty"} <= set(names)
    assert sum(n.startswith("chain-") for n in names) == 12


def test_state_matrix_poles_are_the_analytic_modes(plant) -> None:  # type: ignore[no-untyped-def]
    """eig(A_c) against -zeta w +- i w sqrt(1 - zeta^2) from K phi = w^2 M phi."""
    s_num = la.eigvals(plant.A_c)
    s_ana = plant.poles_continuous()
    a, b = match_nearest(s_num, s_ana)
    np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-10)
    # and the zero-order hold: z = exp(s dt)
    z_num = la.eigvals(plant.A_d)
    a, b = match_nearest(z_num, np.exp(s_ana * plant.dt_s))
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)


def test_damping_is_modal(plant) -> None:  # type: ignore[no-untyped-def]
    w2, Phi = la.eigh(plant.K, plant.M)
    modal_c = Phi.T @ plant.C @ Phi
    w = np.sqrt(w2)
    zeta = np.array([m.damping_ratio for m in plant.modes])
    np.testing.assert_allclose(np.diag(modal_c), 2 * zeta * w, rtol=1e-9)
    off = modal_c - np.diag(np.diag(modal_c))
    assert np.abs(off).max() < 1e-9 * np.abs(modal_c).max()
    assert np.all((zeta > 0.002) & (zeta < 0.06))


def test_ip_anisotropy_couples_x_and_z(plant) -> None:  # type: ignore[no-untyped-def]
    K = plant.K
    # x0-z0 stiffness from the flex joints, against the IP net stiffness
    assert abs(K[0, 5]) > 5e-3 * plant.params.ip_net_stiffness_n_m
    ip = {m.name: m for m in plant.modes}
    assert ip["IP-x"].participation[1] > 1e-3  # the IP x mode moves z too
    assert ip["IP-x"].frequency_hz != pytest.approx(ip["IP-z"].frequency_hz, rel=0.02)


def test_seeded_and_deterministic() -> None:
    a, b, c = superattenuator_plant(3), superattenuator_plant(3), superattenuator_plant(4)
    np.testing.assert_array_equal(a.A_d, b.A_d)
    np.testing.assert_array_equal(a.C_y, b.C_y)
    assert not np.array_equal(a.C_y, c.C_y)  # other calibration errors
    s1 = simulate_experiment(a, "zCorr", 20, seed=9)
    s2 = simulate_experiment(b, "zCorr", 20, seed=9)
    np.testing.assert_array_equal(s1.y, s2.y)


def test_modal_simulation_matches_scipy_dlsim(plant) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(1)
    u = rng.standard_normal((3, 400))
    x0 = rng.standard_normal(plant.n_states) * 1e-3
    xs, x_end = run_modal(plant.A_d, plant.B_d @ u, x0)
    _, _y_ref, x_ref = sig.dlsim(
        (plant.A_d, plant.B_d, np.eye(30), np.zeros((30, 3)), plant.dt_s), u.T, x0=x0
    )
    np.testing.assert_allclose(xs.T, x_ref, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(x_end, plant.A_d @ x_ref[-1] + plant.B_d @ u[:, -1], atol=1e-12)


def test_experiment_drives_one_input_in_band(plant) -> None:  # type: ignore[no-untyped-def]
    sim = simulate_experiment(plant, "tyCorr", 300, seed=2, excitation_rms=0.5)
    assert sim.u.shape == (3, 15000)
    assert sim.y.shape == (3, 15000)
    assert np.all(sim.u[:2] == 0)
    assert sim.u[2].std() == pytest.approx(0.5, rel=0.05)
    f, p = sig.welch(sim.u[2], fs=50, nperseg=4096)
    assert p[f > 15].max() < 1e-3 * p[(f > 0.1) & (f < 3)].mean()
    # the excited channel dominates: tyLvdt responds well above the ambient-only run
    quiet = simulate_experiment(plant, "tyCorr", 300, seed=2, excitation_rms=0.0)
    assert sim.y[2].std() > 20 * quiet.y[2].std()


def test_temperature_drift_shifts_the_ip_by_a_few_percent(plant) -> None:  # type: ignore[no-untyped-def]
    sc = scenario_named("temperature_drift", start_s=100, ramp_s=300)
    sim = simulate_ambient(plant, 600, scenario=sc, seed=1)
    tracks = sim.truth["tracks"]
    ix = next(m.index for m in plant.modes if m.name == "IP-x")
    f0, f1 = tracks[0]["frequency_hz"][ix], tracks[-1]["frequency_hz"][ix]
    assert 0.01 < (f0 - f1) / f0 < 0.08
    assert tracks[-1]["t_s"] >= 390
    # each piece is the plant at that temperature, exactly
    warm = superattenuator_plant(0, ip_temperature_k=sc.temperature_k)
    assert f1 == pytest.approx(warm.modes[ix].frequency_hz, rel=1e-12)
    assert [e["t_s"] for e in sim.truth["timeline"]] == [100, 400]


def test_sensor_scenarios(plant) -> None:  # type: ignore[no-untyped-def]
    base = simulate_ambient(plant, 200, seed=5)
    step = simulate_ambient(
        plant,
        200,
        scenario=scenario_named("sensor_gain_step", start_s=100, gain_factor=1.5),
        seed=5,
    )
    np.testing.assert_allclose(step.y[1, 5000:], 1.5 * base.y[1, 5000:])
    np.testing.assert_array_equal(step.y[1, :5000], base.y[1, :5000])
    dead = simulate_ambient(
        plant, 200, scenario=scenario_named("dead_sensor", start_s=100, channel="xLvdt"), seed=5
    )
    assert dead.y[0, 5000:].std() == pytest.approx(plant.lvdt_noise[0], rel=0.1)
    assert base.y[0, 5000:].std() > 5 * plant.lvdt_noise[0]


def test_write_demo_short(tmp_path: Path) -> None:
    seen: list[float] = []
    demo = write_demo(tmp_path, experiment_s=30, ambient_s=60, progress=seen.append)
    assert seen == sorted(seen)
    assert seen[-1] == 1.0
    assert sorted(p.name for p in demo.all_recordings()) == [
        "WE_ambient_temperature_drift.mcap",
        "WE_exc_tyCorr.mcap",
        "WE_exc_xCorr.mcap",
        "WE_exc_zCorr.mcap",
    ]
    rec = open_recording(demo.experiments["zCorr"])
    assert rec.metadata["excitation"] == "zCorr"
    assert rec.duration_s == pytest.approx(30.0)
    truth = json.loads(demo.truth[rec.path.name].read_text())
    assert truth["excitation"] == "zCorr"
    assert len(truth["plant"]["modes"]) == 15
    _, data = rec.read(["zCorr", "xCorr"])
    assert data[1].max() == 0.0
    assert data[0].std() > 0
    amb = json.loads(demo.truth[demo.ambient.name].read_text())
    assert amb["scenario"]["name"] == "temperature_drift"


def test_experiment_truth_lists_the_excited_modes(plant) -> None:  # type: ignore[no-untyped-def]
    sim = simulate_experiment(plant, "xCorr", 60, seed=3, with_snr=True)
    snr = np.array(sim.truth["mode_snr_db"])
    excited = {m.name for m, e in zip(plant.modes, sim.truth["excited"], strict=True) if e}
    assert {"IP-x", "chain-x1", "chain-x2"} <= excited  # the driven axis' modes stand out
    by_name = dict(zip([m.name for m in plant.modes], snr, strict=True))
    assert by_name["chain-x1"] > by_name["chain-z1"]  # xCorr drives x more than z


@pytest.mark.slow
def test_recordings_identify_back_to_the_plant_modes(plant, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """The three experiments, written and read back, identified together (N4SID, order 30):
    the excited modes come back within 1 % in frequency (the shared bench's criterion)."""
    us, ys, excited = [], [], np.zeros(len(plant.modes), dtype=bool)
    for j, drive in enumerate(("xCorr", "zCorr", "tyCorr")):
        sim = simulate_experiment(plant, drive, 600, seed=11 + j, with_snr=True)
        path, _ = write_simulation(sim, tmp_path / f"{drive}.mcap", chunk_duration_s=10)
        _, data = open_recording(path).read(
            ["xCorr", "zCorr", "tyCorr", "xLvdt", "zLvdt", "tyLvdt"]
        )
        us.append(data[:3])
        ys.append(data[3:])
        excited |= np.array(sim.truth["excited"])
    result = observer.n4sid(us, ys, dt_s=plant.dt_s, order=30)
    ident = np.array([m.frequency_hz for m in observer.mode_table(result.model)])
    true_f = np.array([m.frequency_hz for m in plant.modes])[excited]
    # one-to-one, gated: a pair off by more than 1 % costs the same as no pair, so the
    # assignment never shifts good pairs to cover a mode the data did not resolve
    err = np.abs(ident[:, None] / true_f[None, :] - 1)
    r, c = linear_sum_assignment(np.where(err < 0.01, err, 1.0))
    found = err[r, c] < 0.01
    assert found.sum() >= min(8, excited.sum()), (true_f, ident)


def test_damping_change_scenario(plant) -> None:  # type: ignore[no-untyped-def]
    sc = scenario_named("damping_change", start_s=60, ramp_s=60, damping_factor=0.4)
    sim = simulate_ambient(plant, 180, scenario=sc, seed=2, segment_s=20)
    first, last = sim.truth["tracks"][0], sim.truth["tracks"][-1]
    for m in plant.modes:
        ratio = last["damping_ratio"][m.index] / first["damping_ratio"][m.index]
        assert ratio == pytest.approx(0.4 if m.name.startswith("IP-") else 1.0, rel=1e-9)
        assert last["frequency_hz"][m.index] == pytest.approx(m.frequency_hz, rel=1e-12)


def test_unknown_scenario_and_drive_are_refused(plant) -> None:  # type: ignore[no-untyped-def]
    from recordings import RecordingError

    with pytest.raises(RecordingError, match="unknown scenario 'earthquake'"):
        scenario_named("earthquake")
    with pytest.raises(RecordingError, match="drive must be one of"):
        simulate_experiment(plant, "yCorr", 10)


def test_frequency_step_scenario_moves_one_mode_and_keeps_its_shape(plant) -> None:  # type: ignore[no-untyped-def]
    from recordings import RecordingError

    sc = scenario_named("frequency_step", start_s=60, ramp_s=0, mode=5, frequency_factor=1.01)
    sim = simulate_ambient(plant, 120, scenario=sc, seed=3, segment_s=20)
    first, last = sim.truth["tracks"][0], sim.truth["tracks"][-1]
    ratio = np.array(last["frequency_hz"]) / np.array(first["frequency_hz"])
    expected = np.ones(len(plant.modes))
    expected[5] = 1.01
    np.testing.assert_allclose(ratio, expected, rtol=1e-9)
    # the stiffness is rebuilt from the same mass-normalised shapes: K Phi = M Phi w^2
    s = np.ones(len(plant.modes))
    s[5] = 1.01
    moved = superattenuator_plant(plant.seed, frequency_scale=s)
    w2, Phi = la.eigh(moved.K, moved.M)
    w2_0, Phi_0 = la.eigh(plant.K, plant.M)
    np.testing.assert_allclose(np.abs(np.sum(Phi * (plant.M @ Phi_0), axis=0)), 1.0, atol=1e-8)
    np.testing.assert_allclose(w2 / w2_0, s**2, rtol=1e-9)
    with pytest.raises(RecordingError, match="scenario mode 99"):
        simulate_ambient(plant, 10, scenario=scenario_named("frequency_step", mode=99))
