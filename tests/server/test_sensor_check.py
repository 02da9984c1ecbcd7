"""Bad readouts: a dead, saturated or stepping LVDT invalidates the observer, never a mode."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from srv_helpers import model_document, simulate_document

from server.messages import AlarmInfo
from server.services.alarms import AlarmDB, AlarmEngine, Thresholds
from server.services.events import BlockEvent, NoDataEvent, TrackEvent
from server.services.pipeline import Pipeline, PipelineConfig
from server.services.sensor_check import SensorCheck
from server.services.sources import save_arrays

FS = 10.0
T_FAULT = 900.0


def _blocks(x: np.ndarray, n: int) -> list[np.ndarray]:
    return [x[:, k : k + n] for k in range(0, x.shape[1], n)]


def _clean(seed: int, seconds: float = 600.0) -> np.ndarray:
    data = simulate_document(model_document(), seconds, seed)
    return np.vstack([data["xLvdt"], data["zLvdt"]])


def test_sound_readouts_raise_no_fault() -> None:
    check = SensorCheck(["xLvdt", "zLvdt"])
    for k, b in enumerate(_blocks(_clean(1, 2000.0), 10)):
        assert check.check(k + 1.0, b) == ()


def test_a_dead_readout_is_a_flat_line() -> None:
    y = _clean(2)
    y[1, 3000:] = 0.0
    check = SensorCheck(["xLvdt", "zLvdt"])
    found = [check.check(k + 1.0, b) for k, b in enumerate(_blocks(y, 10))]
    assert all(f == () for f in found[:300])
    assert all([x.channel for x in f] == ["zLvdt"] for f in found[301:])
    assert found[-1][0].reason.startswith("flat line")


def test_saturated_readout_shows_flat_tops_and_the_fault_persists_between_peaks() -> None:
    y = _clean(3)
    rail = float(np.std(y[0]))  # a third of the samples beyond it
    y[0, 3000:] = np.clip(y[0, 3000:], -rail, rail)
    check = SensorCheck(["xLvdt", "zLvdt"], memory_s=60.0)
    found = [check.check(k + 1.0, b) for k, b in enumerate(_blocks(y, 10))]
    assert all(f == () for f in found[:300])
    # the rail is reached every few seconds: every block after is faulty
    assert all([x.channel for x in f] == ["xLvdt"] for f in found[310:])
    assert any(x.reason.startswith("clipping") for f in found[300:] for x in f)


def test_a_stepping_readout_is_found_and_forgotten_after_its_memory() -> None:
    y = _clean(4)
    y[0, 3000:] += 10.0 * float(np.std(y[0]))
    check = SensorCheck(["xLvdt", "zLvdt"], memory_s=30.0)
    found = [check.check(k + 1.0, b) for k, b in enumerate(_blocks(y, 10))]
    assert all(f == () for f in found[:300])
    # the jump falls on a block boundary: the previous block's last sample counts
    assert found[300]
    assert found[300][0].reason.startswith("step")
    assert found[329]
    assert not found[331]
    assert all(f == () for f in found[331:])


def test_non_finite_samples_are_left_to_the_no_data_path() -> None:
    y = _clean(5, 100.0)
    y[0, 200:205] = np.nan
    check = SensorCheck(["xLvdt", "zLvdt"])
    assert all(check.check(k + 1.0, b) == () for k, b in enumerate(_blocks(y, 10)))


def _dead(y: np.ndarray, k0: int) -> None:
    y[0, k0:] = 0.0


def _saturated(y: np.ndarray, k0: int) -> None:
    rail = float(np.std(y[0, :k0]))
    y[0, k0:] = np.clip(y[0, k0:], -rail, rail)


def _stepping(y: np.ndarray, k0: int) -> None:
    # an offset that jumps every 5 minutes (a loose connector, a bad ADC bit)
    s = 10.0 * float(np.std(y[0, :k0]))
    steps = np.arange(y.shape[1] - k0) // int(300 * FS)
    y[0, k0:] += s * (1 + steps % 2)


def _replay(
    tmp_path: Path, fault: Callable[[np.ndarray, int], None] | None, *, sensors: bool = True
) -> list[AlarmInfo]:
    """Replay 30 min of the small plant, ``fault`` on xLvdt from 15 min; return all alarms."""
    doc = model_document()
    data = simulate_document(doc, 1800.0, 7)
    y = np.vstack([data["xLvdt"], data["zLvdt"]])
    if fault is not None:
        fault(y, int(T_FAULT * FS))
    data["xLvdt"], data["zLvdt"] = y
    path = tmp_path / "r.npz"
    save_arrays(path, suspension="WE", sample_rate_hz=FS, data=data)
    pipe = Pipeline(PipelineConfig(session_id="s", source_path=str(path), models=(("m", doc),)))
    refs = {r["index"]: r for r in pipe.info()["models"][0]["modes"]}
    eng = AlarmEngine(AlarmDB(tmp_path / "a.sqlite"), "s", Thresholds(reference_period_s=600.0))
    for ev in pipe.advance(1e9, fast=True):
        if isinstance(ev, BlockEvent):
            eng.observe_data(ev.t, True)
            if sensors:
                eng.observe_sensors(ev.t, ev.sensor_faults)
            eng.observe_health(ev.t, ev.model, ev.nis / ev.p)
        elif isinstance(ev, NoDataEvent):
            eng.observe_data(ev.t, False)
        elif isinstance(ev, TrackEvent):
            r = refs[ev.mode]
            f, z = r["frequency_hz"], r["damping_ratio"]
            s, w = ev.frequency_sigma_hz, ev.window_s
            eng.observe_mode(ev.t, "m", ev.mode, "frequency", ev.frequency_hz, f, s, w)
            eng.observe_mode(
                ev.t, "m", ev.mode, "damping", ev.damping_ratio, z, ev.damping_sigma, w
            )
    return eng.list()


@pytest.mark.parametrize(
    ("fault", "reason"), [(_dead, "flat line"), (_saturated, "clipping"), (_stepping, "step")]
)
def test_a_bad_lvdt_makes_the_observer_invalid_and_raises_no_mode_alarm(
    tmp_path: Path, fault: Callable[[np.ndarray, int], None], reason: str
) -> None:
    alarms = _replay(tmp_path, fault)
    sensor = [a for a in alarms if a.model == "*" and a.kind == "observer_health"]
    assert sensor, "no alarm for the faulty readout"
    fired = [a for a in sensor if a.fired_s is not None]
    assert fired
    assert fired[0].severity == "INVALID"
    assert T_FAULT <= fired[0].fired_s <= T_FAULT + 90.0
    assert "xLvdt" in fired[0].message
    assert reason in fired[0].message
    modes = [a for a in alarms if a.kind in ("frequency", "damping")]
    assert modes == [], [a.message for a in modes]


@pytest.mark.parametrize("fault", [_dead, _saturated])
def test_without_the_check_the_observer_health_misses_a_dead_or_saturated_lvdt(
    tmp_path: Path, fault: Callable[[np.ndarray, int], None]
) -> None:
    """What the check adds: alone, the NIS saw these faults as MINOR at most."""
    alarms = _replay(tmp_path, fault, sensors=False)
    assert not [a for a in alarms if a.fired_s is not None and a.severity == "INVALID"]


def test_estimates_whose_window_holds_a_fault_are_not_judged(tmp_path: Path) -> None:
    f0, w = 0.5, 200.0
    eng = AlarmEngine(AlarmDB(tmp_path / "a.sqlite"), "s", Thresholds(reference_period_s=600.0))
    rng = np.random.default_rng(0)

    def feed(t: float, rel: float) -> list[AlarmInfo]:
        f = f0 * (1 + rel + 1e-3 * rng.standard_normal())
        out = eng.observe_mode(t, "m", 0, "frequency", f, f0, 1e-3 * f0, w)
        return out + eng.observe_mode(t, "m", 0, "damping", 0.01, 0.01, 1e-3, w)

    for t in np.arange(20.0, 1000.0, 20.0):
        assert feed(float(t), 0.0) == []
    eng.observe_sensors(1000.0, [("xLvdt", "flat line")])
    eng.observe_sensors(1010.0, [])
    # a 5 % shift, in windows that hold the fault: not the mode's
    assert all(feed(float(t), 0.05) == [] for t in np.arange(1020.0, 1201.0, 20.0))
    # once the windows are past it, the same shift alarms
    later = [a for t in np.arange(1220.0, 1400.0, 20.0) for a in feed(float(t), 0.05)]
    assert any(a.kind == "frequency" and a.state == "firing" for a in later)


def test_sound_readouts_leave_the_alarms_quiet(tmp_path: Path) -> None:
    alarms = _replay(tmp_path, None)
    assert not [a for a in alarms if a.model == "*"]
    assert not [a for a in alarms if a.kind in ("frequency", "damping") and a.fired_s]


@pytest.mark.parametrize("loops", ["open", "closed"])
def test_sound_superattenuator_readouts_raise_no_fault(loops: str) -> None:
    """The simulator's LVDTs at 50 Hz, ambient, loops open and closed: never faulty."""
    from recordings.sim import scenario_named, simulate_ambient, superattenuator_plant

    sim = simulate_ambient(
        superattenuator_plant(201, variation=1.0),
        600.0,
        scenario=scenario_named("stationary"),
        seed=5,
        excitation_rms=0.0,
        loops=loops,
    )
    check = SensorCheck(["xLvdt", "zLvdt", "tyLvdt"])
    assert all(check.check(k + 1.0, b) == () for k, b in enumerate(_blocks(sim.y, 50)))
