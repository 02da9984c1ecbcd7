"""The simulator in operation: the IP's damping loops closed, against independent oracles."""

from __future__ import annotations

import json
import math
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.signal as sig

from recordings.sim import (
    DampingLoops,
    closed_loop_modes,
    damping_loops,
    scenario_named,
    simulate_ambient,
    superattenuator_plant,
)
from server.cli import main


@pytest.fixture(scope="module")
def plant():  # type: ignore[no-untyped-def]
    return superattenuator_plant(0)


@pytest.fixture(scope="module")
def loops(plant):  # type: ignore[no-untyped-def]
    return damping_loops(plant)


def _controller_oracle(loops: DampingLoops, fs: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """-k w_c s / (s + w_c) by the bilinear transform, written out (Franklin et al. 6.3.1)."""
    wc = 2 * math.pi * loops.corner_hz
    c = 2 * fs  # s = c (z - 1) / (z + 1)
    # k wc s / (s + wc) = k wc c (1 - z^-1) / ((c + wc) + (wc - c) z^-1)
    out = []
    for k in loops.gains:
        b = -k * wc * c * np.array([1.0, -1.0]) / (c + wc)
        a = np.array([1.0, (wc - c) / (c + wc)])
        out.append((b, a))
    return out


def _q_of_nearest_pole(poles_z: np.ndarray, s_ol: complex, dt: float) -> float:
    s = np.log(poles_z.astype(complex)) / dt
    s = s[s.imag > 0]
    near = s[np.argmin(np.abs(np.log(s / s_ol)))]
    return float(abs(near) / (-2 * near.real))


@pytest.mark.parametrize("family_seed", [None, 3, 17])
def test_closed_loop_ip_q_from_the_poles_of_plant_and_controller(family_seed: int | None) -> None:
    """python-control closes the plant with the controller written out: IP Q within 5-10."""
    plant = (
        superattenuator_plant(0)
        if family_seed is None
        else superattenuator_plant(family_seed, variation=1.0)
    )
    loops = damping_loops(plant)
    dt = plant.dt_s
    P = control.ss(plant.A_d, plant.B_d, plant.C_y, np.zeros((3, 3)), dt)
    K = control.append(
        *[control.ss(control.tf(b, a, dt)) for b, a in _controller_oracle(loops, 1 / dt)]
    )
    closed = control.feedback(P, K, sign=+1)  # u = K y: K carries the minus sign
    poles = np.asarray(control.poles(closed))
    assert np.max(np.abs(poles)) < 1.0
    ours = closed_loop_modes(plant, loops)
    for m in plant.modes[:3]:
        assert m.name.startswith("IP-")
        q_open = 1 / (2 * m.damping_ratio)
        q = _q_of_nearest_pole(poles, plant.poles_continuous()[2 * m.index], dt)
        assert 5.0 <= q <= 10.0 < q_open, (m.name, q, q_open)
        assert q == pytest.approx(1 / (2 * ours[m.index][1]), rel=1e-6)
        assert ours[m.index][0] == pytest.approx(m.frequency_hz, rel=0.05)


@pytest.mark.parametrize(
    "scenario",
    [
        scenario_named("stationary"),
        scenario_named("sensor_gain_step", start_s=100.0, gain_factor=1.5, channel="xLvdt"),
        scenario_named("dead_sensor", start_s=100.0, channel="tyLvdt"),
        scenario_named("temperature_drift", start_s=50.0, ramp_s=100.0, temperature_k=4.0),
    ],
    ids=lambda s: s.name,
)
def test_recorded_coil_signal_is_the_controller_applied_to_the_recorded_lvdt(
    plant, loops, scenario
) -> None:  # type: ignore[no-untyped-def]
    """xCorr = C(z) xLvdt, sample by sample, whatever happens to the LVDT or the plant."""
    sim = simulate_ambient(plant, 200.0, scenario=scenario, seed=4, loops=loops, segment_s=20.0)
    k0 = 250  # the oracle starts from rest: its transient (pole 0.88) is gone after 5 s
    for d, (b, a) in enumerate(_controller_oracle(loops, plant.sample_rate_hz)):
        expected = sig.lfilter(b, a, sim.y[d])
        scale = np.abs(sim.u[d]).max()
        np.testing.assert_allclose(sim.u[d, k0:], expected[k0:], rtol=0, atol=1e-9 * scale)
    assert sim.truth["loops"]["gains"] == list(loops.gains)


def test_closed_loop_is_the_open_loop_plus_the_plant_response_to_the_corrections(plant) -> None:  # type: ignore[no-untyped-def]
    """Same ground and noise (same seed, no warm-up): y_closed - y_open = P u_closed."""
    kw = {"seed": 8, "warmup_s": 0.0}
    cl = simulate_ambient(plant, 120.0, loops="closed", **kw)
    ol = simulate_ambient(plant, 120.0, **kw)
    assert np.all(ol.u == 0)
    _, y_u, _ = sig.dlsim((plant.A_d, plant.B_d, plant.C_y, np.zeros((3, 3)), plant.dt_s), cl.u.T)
    scale = np.abs(cl.y).max()
    np.testing.assert_allclose(cl.y - ol.y, y_u.T, rtol=0, atol=1e-8 * scale)
    assert np.abs(cl.y - ol.y).max() > 1e-3 * scale  # the loops do act


@pytest.mark.slow
def test_spectrum_of_the_simulated_lvdts_shows_the_closed_loop_q() -> None:
    """At each IP resonance the closed-loop readout's PSD over the open loop's (same ground
    and noise) is (Q_closed / Q_open)^2: a mode's peak height goes as its Q."""
    plant = superattenuator_plant(0, sample_rate_hz=10.0)  # the IP band needs no 50 Hz
    loops = damping_loops(plant)
    cl = simulate_ambient(plant, 7200.0, seed=3, loops=loops)
    ol = simulate_ambient(plant, 7200.0, seed=3)
    operated = closed_loop_modes(plant, loops)
    for ch, m in zip((1, 0, 2), plant.modes[:3], strict=True):  # IP-z, IP-x, IP-ty
        assert m.dof == ("x", "z", "ty")[ch]
        f, p_cl = sig.welch(cl.y[ch], fs=10.0, nperseg=2**13)
        _, p_ol = sig.welch(ol.y[ch], fs=10.0, nperseg=2**13)
        i = int(np.argmin(np.abs(f - m.frequency_hz)))
        q_open = 1 / (2 * m.damping_ratio)
        q_spectrum = q_open * math.sqrt(p_cl[i] / p_ol[i])
        q_poles = 1 / (2 * operated[m.index][1])
        assert 5.0 <= q_spectrum <= 10.0, (m.name, q_spectrum)
        assert q_spectrum == pytest.approx(q_poles, rel=0.12), m.name


def test_drift_scenarios_in_closed_loop(plant, loops) -> None:  # type: ignore[no-untyped-def]
    """Every plant drift runs in closed loop; the truth gives the modes as operated."""
    ip = [m.index for m in plant.modes[:3]]
    for sc in (
        scenario_named("temperature_drift", start_s=60.0, ramp_s=60.0, temperature_k=4.4),
        scenario_named("damping_change", start_s=60.0, ramp_s=0.0, damping_factor=0.5),
        scenario_named("frequency_step", start_s=60.0, ramp_s=0.0, mode=7, frequency_factor=1.01),
    ):
        sim = simulate_ambient(plant, 180.0, scenario=sc, seed=2, loops=loops, segment_s=20.0)
        first, last = sim.truth["tracks"][0], sim.truth["tracks"][-1]
        f0, f1 = (
            np.array(first["operated"]["frequency_hz"]),
            np.array(last["operated"]["frequency_hz"]),
        )
        z0, z1 = (
            np.array(first["operated"]["damping_ratio"]),
            np.array(last["operated"]["damping_ratio"]),
        )
        np.testing.assert_allclose(z0[ip], [1 / 14, 1 / 14, 1 / 18], rtol=0.02)
        if sc.name == "temperature_drift":  # the IP softens about as with the loops open
            open_shift = np.array(last["frequency_hz"])[ip] / np.array(first["frequency_hz"])[ip]
            np.testing.assert_allclose(f1[ip] / f0[ip], open_shift, rtol=0.01)
            assert np.all(f1[ip[:2]] / f0[ip[:2]] < 0.985)  # IP-z, IP-x: -3 %
        elif sc.name == "damping_change":  # the eddy-current damping halves, the loops' stays
            dz_open = np.array(first["damping_ratio"])[ip] - np.array(last["damping_ratio"])[ip]
            np.testing.assert_allclose(z0[ip] - z1[ip], dz_open, rtol=0.1)
        else:
            assert f1[7] / f0[7] == pytest.approx(1.01, rel=1e-3)
        assert np.all(np.isfinite(sim.u))
        assert np.all(np.isfinite(sim.y))
        assert sim.u.std(axis=1).min() > 0


def test_loops_refuse_bad_settings(plant) -> None:  # type: ignore[no-untyped-def]
    from recordings import RecordingError

    with pytest.raises(RecordingError, match="loop gains"):
        DampingLoops((1.0, -1.0, 1.0))
    with pytest.raises(RecordingError, match="corner_hz"):
        DampingLoops((1.0, 1.0, 1.0), corner_hz=30.0)
    with pytest.raises(RecordingError, match="below the IP modes' open-loop Q"):
        damping_loops(plant, target_q=15.0)
    with pytest.raises(RecordingError, match="loops must be"):
        simulate_ambient(plant, 10.0, loops="half")  # type: ignore[arg-type]
    with pytest.raises(RecordingError, match="the loops run at 10 Hz"):
        simulate_ambient(plant, 10.0, loops=DampingLoops((1.0, 1.0, 1.0), 1.0, 10.0))


def test_cli_simulates_a_closed_loop_session_of_a_family_plant(tmp_path: Path) -> None:
    out = tmp_path / "amb.mcap"
    args = ["simulate", str(out), "--kind", "ambient", "--scenario", "temperature_drift"]
    assert (
        main([*args, "--loops", "closed", "--variation", "1", "--seed", "4", "--duration-s", "30"])
        == 0
    )
    truth = json.loads((tmp_path / "amb.truth.json").read_text())
    assert truth["loops"]["kind"] == "velocity_damping"
    assert truth["plant"]["variation"] == 1.0
    assert truth["plant"]["modes"] == superattenuator_plant(4, variation=1.0).mode_table()
    assert main(["simulate", str(tmp_path / "d"), "--loops", "closed"]) == 1
