"""The plant family: members differ within the spread, reproducibly; nominal stays nominal."""

from __future__ import annotations

import numpy as np
import pytest

from recordings import RecordingError
from recordings.sim import scenario_named, simulate_ambient, superattenuator_plant

SEEDS = (1, 2, 5, 9, 23)


def _f(plant) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.array([m.frequency_hz for m in plant.modes])


def _zeta(plant) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.array([m.damping_ratio for m in plant.modes])


def test_the_nominal_plant_is_the_default_and_variation_zero() -> None:
    a, b = superattenuator_plant(3), superattenuator_plant(3, variation=0.0)
    for name in ("A_d", "B_d", "G_d", "C_y", "S_g", "K", "C"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.variation == 0.0
    assert a.params == superattenuator_plant(0).params  # nominal parameters for every seed


@pytest.mark.parametrize("seed", SEEDS)
def test_members_stay_within_15_percent_and_vary_every_kind_of_parameter(seed: int) -> None:
    nominal = superattenuator_plant(seed)
    member = superattenuator_plant(seed, variation=1.0)
    ratio = _f(member) / _f(nominal)
    assert np.all(np.abs(ratio - 1.0) <= 0.15), ratio
    assert np.abs(ratio - 1.0).max() > 0.01  # the frequencies did move
    z_ratio = _zeta(member)[:3] / _zeta(nominal)[:3]
    assert np.all(np.abs(z_ratio - 1.0) > 1e-3)  # the IP damping too
    p, q = member.params, nominal.params
    assert p.ip_anisotropy != q.ip_anisotropy  # the couplings
    assert p.calibration_gain_error != q.calibration_gain_error  # the calibration
    assert not np.allclose(member.C_y, nominal.C_y, rtol=1e-6)
    assert {m.name for m in member.modes[:3]} == {"IP-x", "IP-z", "IP-ty"}


def test_members_are_reproducible_and_differ_from_seed_to_seed() -> None:
    plants = [superattenuator_plant(s, variation=1.0) for s in SEEDS]
    again = superattenuator_plant(SEEDS[0], variation=1.0)
    np.testing.assert_array_equal(again.A_d, plants[0].A_d)
    np.testing.assert_array_equal(again.C_y, plants[0].C_y)
    f = np.array([_f(p) for p in plants])
    for i in range(len(SEEDS)):
        for j in range(i):
            assert np.abs(f[i] / f[j] - 1).max() > 0.005, (SEEDS[i], SEEDS[j])
    half = superattenuator_plant(SEEDS[0], variation=0.5)
    shift_half = np.abs(_f(half) / _f(superattenuator_plant(SEEDS[0])) - 1).max()
    assert 0 < shift_half < 0.15


def test_scenarios_rebuild_the_member_not_the_nominal_plant() -> None:
    member = superattenuator_plant(5, variation=1.0)
    sc = scenario_named("frequency_step", start_s=40.0, ramp_s=0.0, mode=4, frequency_factor=1.02)
    sim = simulate_ambient(member, 80.0, scenario=sc, seed=1, segment_s=20.0)
    first, last = sim.truth["tracks"][0], sim.truth["tracks"][-1]
    np.testing.assert_allclose(first["frequency_hz"], _f(member), rtol=1e-9)
    expected = np.ones(15)
    expected[4] = 1.02
    np.testing.assert_allclose(np.array(last["frequency_hz"]) / _f(member), expected, rtol=1e-9)
    assert sim.truth["plant"]["variation"] == 1.0
    assert sim.truth["plant"]["parameters"]["ip_anisotropy"] == member.params.ip_anisotropy


def test_bad_variation_is_refused() -> None:
    with pytest.raises(RecordingError, match="variation must lie in"):
        superattenuator_plant(0, variation=1.5)
