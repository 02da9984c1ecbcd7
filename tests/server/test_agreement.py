"""The agreement of an LVDT and an accelerometer observer, mode by mode (unit level).

Synthetic pipeline events: two models whose modes match by frequency, each side's
tracked estimates and modal-state amplitudes, and the verdict and alarm reading.
"""

from __future__ import annotations

import math

import pytest

from server.services.agreement import (
    CALIBRATION_TOLERANCE,
    HOLD_S,
    K_SIGMA,
    AgreementMonitor,
    ModeGeometry,
    ModelSensors,
    pair_modes,
    sensor_kind,
)
from server.services.events import BlockEvent, Event, TrackEvent

F1, F2 = 0.0433, 0.0906
W1 = 2 * math.pi * F1


def _geom(pos: int, index: int, f: float, c: float) -> ModeGeometry:
    return ModeGeometry(pos, index, f, 0.04, {"x": c, "z": 0.1 * c}, {"x": 0.0, "z": 0.0})


def _monitor(acc_f1: float = F1) -> AgreementMonitor:
    lvdt = ModelSensors("L", "lvdt", (_geom(0, 0, F1, 1.0), _geom(1, 1, F2, 1.0)))
    # the accelerometer model: the same modes (its own index order), C in m/s^2 per state
    acc = ModelSensors("A", "acc", (_geom(0, 3, acc_f1, W1**2), _geom(1, 4, F2, 1.0)))
    return AgreementMonitor([lvdt, acc])


def _block(t: float, model: str, amps: tuple[float, ...]) -> BlockEvent:
    return BlockEvent(t, model, amps, (0.0, 0.0), 1.0, 10, 3, 0.0, 10)


def _track(t: float, model: str, mode: int, f: float, z: float = 0.04) -> TrackEvent:
    return TrackEvent(t, model, mode, f, 1e-4, 1e-4, z, 0.002, 600.0, "arx")


def _run(mon: AgreementMonitor, acc_gain: float, f_acc: float = F1, t_end: float = 900.0) -> None:
    t = 0.0
    k = 0
    while t < t_end:
        t += 1.0
        k += 1
        a = 1e-4 * (1 + 0.1 * math.sin(0.05 * t))  # the mode's amplitude breathes
        ev: list[Event] = [_block(t, "L", (a, a)), _block(t, "A", (acc_gain * a, acc_gain * a))]
        if k % 30 == 0:
            ev += [_track(t, "L", 0, F1), _track(t, "A", 3, f_acc)]
        mon.observe(ev)


def test_sensor_kinds_and_mode_matching() -> None:
    assert sensor_kind(["xLvdt", "zLvdt", "tyLvdt"]) == "lvdt"
    assert sensor_kind(["WE/xAcc", "WE/tyAcc"]) == "acc"
    assert sensor_kind(["xLvdt", "xAcc"]) is None
    assert sensor_kind(["xIn"]) is None
    a = [_geom(0, 0, 0.039, 1), _geom(1, 1, 0.0433, 1), _geom(2, 2, 0.0906, 1)]
    b = [_geom(0, 5, 0.0435, 1), _geom(1, 6, 0.0902, 1), _geom(2, 7, 0.3, 1)]
    pairs = [
        (x.index, y.index)
        for x, y in pair_modes(
            ModelSensors("L", "lvdt", tuple(a)), ModelSensors("A", "acc", tuple(b))
        )
    ]
    # one shape for all: the frequency decides; 0.039 Hz is left alone (0.0435 is 0.0433's)
    assert pairs == [(1, 5), (2, 6)]
    # a shape the other model's mode does not have is no pair, at the same frequency
    yaw = ModeGeometry(0, 9, 0.0434, 0.04, {"x": 0.0, "z": 1.0}, {"x": 0.0, "z": 0.0})
    lone = ModelSensors("A", "acc", (yaw,))
    assert pair_modes(ModelSensors("L", "lvdt", (a[1],)), lone) == []
    # no shared readout: nothing to compare
    other = ModeGeometry(0, 9, 0.0433, 0.04, {"ty": 1.0}, {"ty": 0.0})
    assert pair_modes(ModelSensors("L", "lvdt", (a[1],)), ModelSensors("A", "acc", (other,))) == []


def test_consistent_observers_agree() -> None:
    mon = _monitor()
    assert mon.active
    _run(mon, acc_gain=1.0)
    (fr,) = mon.frames(900.0)
    e = fr.modes[0]
    assert (e.lvdt_mode, e.acc_mode) == (0, 3)
    assert e.state == "agree"
    assert e.amplitude_ratio == pytest.approx(1.0, rel=1e-6)  # acc / w^2 = displacement
    assert e.lvdt_amplitude_m == pytest.approx(1e-4, rel=0.1)
    assert e.frequency_sigmas == pytest.approx(0.0)
    (_, mode, r), _ = mon.readings([fr])
    assert mode == 0
    assert r.score < r.clear_at


def test_an_accelerometer_off_by_30_percent_disagrees_in_amplitude_only() -> None:
    mon = _monitor()
    _run(mon, acc_gain=1.3)
    (fr,) = mon.frames(900.0)
    e = fr.modes[0]
    assert e.state == "disagree"
    assert e.worst == "amplitude"
    assert e.amplitude_ratio == pytest.approx(1.3, rel=1e-3)
    # the scatter is nil here: the sigma is the calibration tolerance
    assert e.amplitude_sigmas == pytest.approx(math.log(1.3) / CALIBRATION_TOLERANCE, rel=0.05)
    (_, _, r), _ = mon.readings([fr])
    assert r.score > r.set_at == K_SIGMA
    assert r.severity == "MINOR"  # a calibration: frequency and damping stay valid
    assert r.hold_s == HOLD_S
    assert "L" in r.message
    assert "A" in r.message
    assert "mode 0" in r.message


def test_a_frequency_disagreement_invalidates() -> None:
    mon = _monitor()
    _run(mon, acc_gain=1.0, f_acc=F1 * 1.01)  # 4.3e-4 Hz apart, sigmas 1e-4 each
    (fr,) = mon.frames(900.0)
    e = fr.modes[0]
    assert e.state == "disagree"
    assert e.worst == "frequency"
    assert e.frequency_sigmas == pytest.approx(F1 * 0.01 / math.hypot(1e-4, 1e-4))
    (_, _, r), _ = mon.readings([fr])
    assert r.severity == "INVALID"


def test_warming_up_then_reset_when_time_goes_back() -> None:
    mon = _monitor()
    _run(mon, acc_gain=1.0, t_end=100.0)  # the amplitude window needs 300 s
    (fr,) = mon.frames(100.0)
    assert fr.modes[0].state == "warming_up"
    assert fr.modes[0].amplitude_ratio is None
    _run(mon, acc_gain=1.0, t_end=900.0)
    assert mon.frames(900.0)[0].modes[0].state == "agree"
    mon.observe([_block(1.0, "L", (1e-4, 1e-4))])  # a seek or a new pass
    assert mon.frames(1.0)[0].modes[0].state == "warming_up"


def test_no_pair_no_frames() -> None:
    only = AgreementMonitor([ModelSensors("L", "lvdt", (_geom(0, 0, F1, 1.0),))])
    assert not only.active
    assert only.step([_block(1.0, "L", (1.0,))], 1.0, lambda *a: []) == ([], [])
