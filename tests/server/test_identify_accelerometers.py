"""``modescope identify --outputs xAcc,zAcc,tyAcc``: an accelerometer model of the simulator.

The paper's three one-input 1800 s experiments with the top-ring accelerometers recorded;
the accelerometer model's IP-x and IP-z modes match the plant's (which the LVDT model of
the same experiments finds: 0.0390 / 0.0433 Hz, damping 0.045 both) within 2 % in
frequency and 30 % in damping. With 900 s experiments the accelerometer model merges the
two (one mode at 0.0417 Hz); its IP-ty mode (0.0906 Hz) is not found at order 30 (N4SID or
CVA), the accelerometers' response there being a weak peak beside the chain's, weighted
by ``w^2``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from observer import modal_form, model_from_document
from recordings.sim import simulate_experiment, superattenuator_plant, write_simulation
from server.cli import main

# one accelerometer identification of 3 x 1800 s: 3-4 min on the loaded two cores
pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

INPUTS = "xCorr,zCorr,tyCorr"


@pytest.fixture(scope="module")
def experiments(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    plant = superattenuator_plant(0)
    d = tmp_path_factory.mktemp("acc_exp")
    out = []
    for j, drive in enumerate(INPUTS.split(",")):
        sim = simulate_experiment(plant, drive, 1800.0, seed=1 + j, accelerometers=True)
        out.append(write_simulation(sim, d / f"exp_{drive}.mcap")[0])
    return out


def _near(modes: list[dict[str, float]], f: float) -> dict[str, float]:
    return min(modes, key=lambda m: abs(m["frequency_hz"] - f))


def test_accelerometer_model_modes_match_the_lvdt_models(
    experiments: list[Path], tmp_path: Path
) -> None:
    out = tmp_path / "acc_model.json"
    args = [str(p) for p in experiments]
    cli = ["--inputs", INPUTS, "--outputs", "xAcc,zAcc,tyAcc", "--order", "30", "-o", str(out)]
    rc = main(["identify", *args, *cli])
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["outputs"] == ["xAcc", "zAcc", "tyAcc"]
    assert any(abs(v) > 0 for row in doc["D"] for v in row)  # the drives' feedthrough
    acc = [
        {"frequency_hz": m.frequency_hz, "damping_ratio": m.damping_ratio}
        for m in modal_form(model_from_document(doc)).modes
    ]
    plant = superattenuator_plant(0)
    for truth in plant.modes:
        if truth.name not in ("IP-x", "IP-z"):
            continue
        a = _near(acc, truth.frequency_hz)
        assert a["frequency_hz"] == pytest.approx(truth.frequency_hz, rel=0.02), truth.name
        assert a["damping_ratio"] == pytest.approx(truth.damping_ratio, rel=0.3), truth.name
