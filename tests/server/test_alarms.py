"""The alarm state machine with a fake session clock, and its persistence in SQLite."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from server.services.alarms import AlarmDB, AlarmEngine, Thresholds

TH = Thresholds(set_sigma=4, clear_sigma=2.5, major_sigma=8, hold_s=60, reference_period_s=1500)
F0 = 0.5


def _feed(eng: AlarmEngine, t0: float, t1: float, rel: float, rng: np.random.Generator) -> list:
    """Tracked frequency every 30 s with 0.1 % noise and a relative offset ``rel``."""
    out = []
    for t in np.arange(t0, t1, 30.0):
        f = F0 * (1 + rel + 1e-3 * rng.standard_normal())
        out += eng.observe_mode(float(t), "m", 0, "frequency", f, F0, 1e-4)
    return out


@pytest.fixture
def db(tmp_path: Path) -> AlarmDB:
    return AlarmDB(tmp_path / "alarms.sqlite")


def test_stationary_data_raises_nothing(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", TH)
    rng = np.random.default_rng(0)
    assert _feed(eng, 0, 7200, 0.0, rng) == []
    lim = eng.limits("m", 0, "frequency", F0)
    assert lim is not None
    lo, hi = lim["MINOR"]
    assert lo < F0 < hi
    assert lim["MAJOR"][0] < lo
    assert hi < lim["MAJOR"][1]


def test_pending_firing_resolved_lifecycle(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", TH)
    rng = np.random.default_rng(1)
    _feed(eng, 0, 1800, 0.0, rng)  # reference period, calibrated at 1500 s
    changes = _feed(eng, 1800, 2100, 0.02, rng)  # +2 %: ~20 sigma
    states = [a.state for a in changes]
    assert states[:2] == ["pending", "firing"]
    fired = changes[1]
    assert fired.severity == "MAJOR"
    assert fired.fired_s is not None
    assert fired.fired_s - changes[0].since_s >= TH.hold_s
    assert fired.reference == pytest.approx(F0)
    changes = _feed(eng, 2100, 2400, 0.0, rng)
    assert [a.state for a in changes] == ["resolved"]
    assert changes[0].since_s - 2100 >= TH.hold_s - 30
    assert changes[0].id == fired.id


def test_short_excursion_never_fires(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", TH)
    rng = np.random.default_rng(2)
    _feed(eng, 0, 1800, 0.0, rng)
    changes = _feed(eng, 1800, 1830, 0.02, rng)  # one window only
    changes += _feed(eng, 1830, 2100, 0.0, rng)
    assert [a.state for a in changes] == ["pending", "resolved"]
    assert changes[-1].fired_s is None


def test_hysteresis_between_set_and_clear(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", TH)
    rng = np.random.default_rng(3)
    _feed(eng, 0, 1800, 0.0, rng)
    spread = eng.limits("m", 0, "frequency", F0)
    assert spread is not None
    sigma_rel = (spread["MINOR"][1] / F0 - 1) / 4
    ch = _feed(eng, 1800, 2000, 6 * sigma_rel, rng)
    assert ch[-1].state == "firing"
    assert ch[-1].severity == "MINOR"
    # between clear (2.5) and set (4): stays firing
    assert _feed(eng, 2000, 2600, 3.2 * sigma_rel, rng) == []


def test_alarms_survive_a_restart_with_ack_and_shelve(db: AlarmDB, tmp_path: Path) -> None:
    eng = AlarmEngine(db, "s", TH)
    rng = np.random.default_rng(4)
    _feed(eng, 0, 1800, 0.0, rng)
    fired = _feed(eng, 1800, 2100, 0.02, rng)[-1]
    eng.acknowledge(fired.id, author="ada")
    eng.shelve(fired.id, author="ada", reason="maintenance", until_s=5000)
    db.close()
    eng2 = AlarmEngine(AlarmDB(tmp_path / "alarms.sqlite"), "s", TH)
    [a] = eng2.list()
    assert a.id == fired.id
    assert a.state == "firing"
    assert a.acknowledged
    assert a.acknowledged_by == "ada"
    assert a.shelve_reason == "maintenance"
    assert a.shelved_until_s == 5000
    assert AlarmEngine(AlarmDB(tmp_path / "alarms.sqlite"), "other", TH).list() == []


def test_no_data_is_invalid_and_clears(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", TH)
    assert eng.observe_data(0.0, True) == []
    [a] = eng.observe_data(10.0, False)
    assert (a.kind, a.state, a.severity) == ("no_data", "pending", "INVALID")
    [a] = eng.observe_data(80.0, False)
    assert a.state == "firing"
    eng.observe_data(90.0, True)
    [a] = eng.observe_data(160.0, True)
    assert a.state == "resolved"


def test_broken_observer_is_invalid(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", TH)
    for t in range(0, 400, 10):
        assert eng.observe_health(float(t), "m", 1.0 + 0.01 * (t % 3)) == []
    [a] = eng.observe_health(400.0, "m", float("nan"))
    assert (a.kind, a.severity) == ("observer_health", "INVALID")


def test_unknown_alarm(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", TH)
    with pytest.raises(KeyError, match="no alarm"):
        eng.acknowledge("nope", author="x")


def test_reference_spread_is_rescaled_to_longer_windows(db: AlarmDB) -> None:
    """An IP mode calibrated on short windows still alarms once its windows are long."""
    eng = AlarmEngine(db, "s", TH)
    rng = np.random.default_rng(5)
    for t in np.arange(0, 1800, 30.0):  # 200 s windows, 1 % scatter
        f = F0 * (1 + 0.01 * rng.standard_normal())
        eng.observe_mode(float(t), "m", 0, "frequency", f, F0, 1e-4, 200.0)
    # 1800 s windows: scatter sqrt(200/1800) = 1/3 of that; a 2 % shift is 6 such sigmas
    states = []
    for t in np.arange(1800, 2400, 30.0):
        f = F0 * (1.02 + 0.003 * rng.standard_normal())
        states += [
            a.state for a in eng.observe_mode(float(t), "m", 0, "frequency", f, F0, 1e-4, 1800.0)
        ]
    assert "firing" in states
    # the same shift seen through the short windows stays below 4 sigma
    eng2 = AlarmEngine(db, "s2", TH)
    for t in np.arange(0, 1800, 30.0):
        eng2.observe_mode(
            float(t), "m", 0, "frequency", F0 * (1 + 0.01 * rng.standard_normal()), F0, 1e-4, 200.0
        )
    quiet = []
    for t in np.arange(1800, 2400, 30.0):
        quiet += eng2.observe_mode(float(t), "m", 0, "frequency", F0 * 1.02, F0, 1e-4, 200.0)
    assert [a.state for a in quiet if a.state == "firing"] == []
