"""Identification from a single-excitation recording leaves the silent coils out."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from recordings.sim import simulate_experiment, superattenuator_plant, write_simulation
from server.services.identify import default_signals, identify_recordings
from server.services.sources import open_source


def test_all_zero_inputs_are_left_out_with_a_note(tmp_path: Path) -> None:
    sim = simulate_experiment(superattenuator_plant(0), "xCorr", 300.0, seed=3)
    assert not np.any(sim.u[1])
    assert not np.any(sim.u[2])
    path, _ = write_simulation(sim, tmp_path / "exc_x.mcap")
    ins, outs = default_signals(list(open_source(path).signals))
    assert sorted(ins) == ["tyCorr", "xCorr", "zCorr"]
    res = identify_recordings([str(path)], ins, outs, 6)
    assert res["document"]["inputs"] == ["xCorr"]
    [note] = res["extra"]["notes"]
    assert "tyCorr" in note
    assert "zCorr" in note
    assert "xCorr" not in note
    B = np.asarray(res["document"]["B"])
    assert B.shape == (6, 1)
