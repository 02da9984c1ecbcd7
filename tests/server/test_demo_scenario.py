"""What the embedded demo relies on in the simulator: its early chain-mode step, its parts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from recordings import RecordingError
from recordings.sim import scenario_named, simulate_ambient, superattenuator_plant, write_demo


def test_temperature_drift_with_an_extra_step_of_one_mode() -> None:
    plant = superattenuator_plant(0)
    sc = scenario_named(
        "temperature_drift",
        start_s=1000.0,  # the drift starts after this short session: only the step acts
        ramp_s=100.0,
        temperature_k=3.0,
        step_mode=7,
        step_start_s=40.0,
        step_stop_s=80.0,
        step_factor=1.01,
    )
    sim = simulate_ambient(plant, 120.0, scenario=sc, seed=1, segment_s=20.0)
    tracks = sim.truth["tracks"]
    f = {tr["t_s"]: np.array(tr["frequency_hz"]) for tr in tracks}
    base = np.array([m.frequency_hz for m in plant.modes])
    expected = np.ones(len(plant.modes))
    expected[7] = 1.01
    np.testing.assert_allclose(f[40.0] / base, expected, rtol=1e-9)
    np.testing.assert_allclose(f[80.0] / base, 1.0, rtol=1e-9)
    assert f[0.0] == pytest.approx(base)
    events = [e["event"] for e in sim.truth["timeline"]]
    assert f"{plant.modes[7].name} frequency x1.01" in events
    assert sim.truth["scenario"]["step_mode"] == 7
    with pytest.raises(RecordingError, match="step_mode 99"):
        simulate_ambient(plant, 10.0, scenario=scenario_named("temperature_drift", step_mode=99))


def test_demo_parts_write_the_same_files_as_all(tmp_path: Path) -> None:
    kw = {"experiment_s": 20.0, "ambient_s": 40.0}
    whole = write_demo(tmp_path / "all", **kw)
    exp = write_demo(tmp_path / "split", parts="experiments", **kw)
    amb = write_demo(tmp_path / "split", parts="ambient", **kw)
    assert exp.ambient == amb.ambient
    for a, b in [
        *zip(whole.experiments.values(), exp.experiments.values(), strict=True),
        (whole.ambient, amb.ambient),
    ]:
        assert a.name == b.name
        assert a.read_bytes() == b.read_bytes()
    with pytest.raises(RecordingError, match="parts must be"):
        write_demo(tmp_path / "x", parts="some", **kw)
