"""The demo's second suspension: WI is another member of the simulator's family than WE."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from recordings import open_recording
from recordings.sim import superattenuator_plant, write_demo
from recordings.sim.family import FREQUENCY_SPREAD


def test_a_wi_demo_set_is_its_own_plant_under_its_own_names(tmp_path: Path) -> None:
    demo = write_demo(
        tmp_path, seed=1, variation=1.0, suspension="WI", experiment_s=20.0, ambient_s=40.0
    )
    names = sorted(p.name for p in demo.all_recordings())
    assert names == [
        "WI_ambient_temperature_drift.mcap",
        "WI_exc_tyCorr.mcap",
        "WI_exc_xCorr.mcap",
        "WI_exc_zCorr.mcap",
    ]
    for path in demo.all_recordings():
        rec = open_recording(path)
        assert rec.suspensions == ("WI",)
        assert rec.metadata["suspension"] == "WI"
    truth = json.loads(demo.plant_truth.read_text())
    assert demo.plant_truth.name == "WI_plant.truth.json"
    assert truth["seed"] == 1
    assert truth["variation"] == 1.0
    f_wi = np.array([m["frequency_hz"] for m in truth["modes"]])
    # the family member (seed 1, full variation), not the nominal plant the WE demo uses
    member = superattenuator_plant(1, variation=1.0)
    np.testing.assert_allclose(f_wi, [m.frequency_hz for m in member.modes], rtol=1e-12)
    f_we = np.array([m.frequency_hz for m in superattenuator_plant(0).modes])
    assert np.max(np.abs(f_wi / f_we - 1)) > 0.01  # a different suspension's modes
    f_nominal = np.array([m.frequency_hz for m in superattenuator_plant(1).modes])
    assert np.all(np.abs(f_wi / f_nominal - 1) <= FREQUENCY_SPREAD + 1e-12)
