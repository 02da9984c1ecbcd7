"""The alarm state machine with a fake session clock, and its persistence in SQLite."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from server.services.alarms import AlarmDB, AlarmEngine, Reading, Thresholds
from server.services.alarms.lifecycle import Level

TH = Thresholds(
    set_sigma=4,
    clear_sigma=2.5,
    major_sigma=8,
    hold_s=60,
    reference_period_s=1500,
    false_alarms_per_day=None,
    frequency_statistic="median",
)
F0 = 0.5


def _feed(eng: AlarmEngine, t0: float, t1: float, rel: float, rng: np.random.Generator) -> list:
    """Tracked frequency every 30 s with 0.1 % noise (its stated sigma) and an offset ``rel``."""
    out = []
    for t in np.arange(t0, t1, 30.0):
        f = F0 * (1 + rel + 1e-3 * rng.standard_normal())
        out += eng.observe_mode(float(t), "m", 0, "frequency", f, F0, 1e-3 * F0)
        # a damping estimate near the model's, so that the mode counts as trackable
        out += eng.observe_mode(float(t), "m", 0, "damping", 0.01, 0.01, 1e-3)
    return out


def _damping(eng: AlarmEngine, t: float) -> None:
    """A damping estimate equal to the model's: the mode counts as trackable."""
    eng.observe_mode(t, "m", 0, "damping", 0.01, 0.01, 1e-3)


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
    th = Thresholds(**{**TH.__dict__, "hold_estimates": 4})
    eng = AlarmEngine(db, "s", th)
    rng = np.random.default_rng(2)
    _feed(eng, 0, 1800, 0.0, rng)
    # three windows of five: the running median stays displaced for three estimates (90 s),
    # shorter than the hold
    changes = _feed(eng, 1800, 1890, 0.02, rng)
    changes += _feed(eng, 1890, 2100, 0.0, rng)
    assert [a.state for a in changes] == ["pending", "resolved"]
    assert changes[-1].fired_s is None


def test_isolated_outlier_window_is_ignored(db: AlarmDB) -> None:
    """The tracker sometimes matches a neighbour's pole for one window: the median drops it."""
    eng = AlarmEngine(db, "s", TH)
    rng = np.random.default_rng(6)
    _feed(eng, 0, 1800, 0.0, rng)
    changes = _feed(eng, 1800, 1860, 0.10, rng)  # two of five windows 100 sigma off
    changes += _feed(eng, 1860, 2400, 0.0, rng)
    assert changes == []
    single = Thresholds(**{**TH.__dict__, "smooth_estimates": 1})
    eng1 = AlarmEngine(db, "s1", single)
    _feed(eng1, 0, 1800, 0.0, rng)
    assert [a.state for a in _feed(eng1, 1800, 1830, 0.10, rng)] == ["pending"]


def test_hold_lasts_at_least_two_estimates(db: AlarmDB) -> None:
    """An IP mode's estimate comes every few minutes: one estimate above set never fires."""
    eng = AlarmEngine(db, "s", TH)
    rng = np.random.default_rng(7)
    states = []
    for t in np.arange(0, 6000, 180.0):  # one estimate every 180 s, hold_s is only 60
        rel = 0.02 if t >= 3000 else 0.0
        f = F0 * (1 + rel + 1e-3 * rng.standard_normal())
        _damping(eng, float(t))
        states += [
            (float(t), a.state)
            for a in eng.observe_mode(float(t), "m", 0, "frequency", f, F0, 1e-3 * F0)
        ]
    pending = next(t for t, s in states if s == "pending")
    fired = next(t for t, s in states if s == "firing")
    assert fired - pending >= 2 * 180.0


def test_untrackable_mode_raises_nothing(db: AlarmDB) -> None:
    """A tracker reporting ten times the model's damping is not locked on the mode."""
    eng = AlarmEngine(db, "s", TH)
    rng = np.random.default_rng(8)
    out = []
    for t in np.arange(0, 4000, 30.0):
        rel = 0.05 if t > 2000 else 0.0
        f = F0 * (1 + rel + 1e-3 * rng.standard_normal())
        out += eng.observe_mode(float(t), "m", 0, "frequency", f, F0, 1e-4)
        out += eng.observe_mode(
            float(t), "m", 0, "damping", 0.05 * (1 + 0.1 * rng.random()), 0.005, 1e-4
        )
    assert not eng.trackable("m", 0)
    assert out == []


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
    eng.acknowledge(fired.id, author="ada", reason="known drift")
    eng.shelve(fired.id, author="ada", reason="maintenance", duration_s=3600)
    db.close()
    eng2 = AlarmEngine(AlarmDB(tmp_path / "alarms.sqlite"), "s", TH)
    [a] = eng2.list()
    assert a.id == fired.id
    assert a.state == "firing"
    assert a.acknowledged
    assert a.acknowledged_by == "ada"
    assert a.ack_reason == "known drift"
    assert a.shelve_reason == "maintenance"
    assert a.isa_state == "shelved"
    assert a.shelved_until_utc is not None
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
        _damping(eng, float(t))
        eng.observe_mode(float(t), "m", 0, "frequency", f, F0, 0.01 * F0, 200.0)
    # 1800 s windows: scatter sqrt(200/1800) = 1/3 of that; a 3 % shift is 9 such sigmas
    states = []
    for t in np.arange(1800, 2400, 30.0):
        f = F0 * (1.03 + 0.0033 * rng.standard_normal())
        _damping(eng, float(t))
        states += [
            a.state
            for a in eng.observe_mode(float(t), "m", 0, "frequency", f, F0, 0.0033 * F0, 1800.0)
        ]
    assert "firing" in states
    # the same shift seen through the short windows stays below 4 sigma
    eng2 = AlarmEngine(db, "s2", TH)
    for t in np.arange(0, 1800, 30.0):
        _damping(eng2, float(t))
        eng2.observe_mode(
            float(t),
            "m",
            0,
            "frequency",
            F0 * (1 + 0.01 * rng.standard_normal()),
            F0,
            0.01 * F0,
            200.0,
        )
    quiet = []
    for t in np.arange(1800, 2400, 30.0):
        _damping(eng2, float(t))
        quiet += eng2.observe_mode(float(t), "m", 0, "frequency", F0 * 1.03, F0, 0.01 * F0, 200.0)
    assert eng2.trackable("m", 0)
    assert [a.state for a in quiet if a.state == "firing"] == []


def test_new_pass_closes_open_alarms_and_recalibrates(db: AlarmDB, tmp_path: Path) -> None:
    """A looping replay goes back in time: the last pass's alarms close, history stays."""
    eng = AlarmEngine(db, "s", TH)
    rng = np.random.default_rng(9)
    _feed(eng, 0, 1800, 0.0, rng)
    fired = _feed(eng, 1800, 2100, 0.02, rng)[-1]
    assert fired.state == "firing"
    pending = _feed(eng, 2100, 2130, 0.2, rng)  # nothing new: the same alarm keeps firing
    assert pending == []
    [closed] = eng.new_pass(0.0, "closed: the replay looped")
    assert closed.id == fired.id
    assert closed.state == "resolved"
    assert closed.message.endswith("(closed: the replay looped)")
    assert eng.limits("m", 0, "frequency", F0) is None  # calibrated again from the new pass
    assert _feed(eng, 0, 1800, 0.0, rng) == []
    # a later engine on the same database sees the whole history, nothing open
    again = AlarmEngine(AlarmDB(tmp_path / "alarms.sqlite"), "s", TH)
    assert [(a.id, a.state) for a in again.list()] == [(fired.id, "resolved")]


def test_seeking_back_restarts_the_running_median(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", TH)
    rng = np.random.default_rng(10)
    _feed(eng, 0, 1800, 0.0, rng)
    assert _feed(eng, 600, 900, 0.0, rng) == []  # session time went back by 20 minutes
    changes = _feed(eng, 900, 1200, 0.02, rng)
    assert [a.state for a in changes][:2] == ["pending", "firing"]


# ---------------------------------------------------------------------- CUSUM (the default)
CU = Thresholds(reference_period_s=1500, hold_s=60)


def _feed_w(
    eng: AlarmEngine,
    t0: float,
    t1: float,
    rel: float,
    rng: np.random.Generator,
    *,
    window_s: float = 300.0,
    step_s: float = 30.0,
    sigma_rel: float = 1e-3,
) -> list:
    """Overlapping-window estimates every ``step_s``: moving averages of white noise.

    Per window the scatter is ``sigma_rel`` (what a tracker would state); successive
    windows share ``1 - step_s / window_s`` of their data, as the pipeline's do.
    """
    out = []
    n = int(window_s / step_s)
    # the white noise behind the windows: variance sigma_rel^2 n per step
    state = getattr(eng, "_test_noise", [])
    for t in np.arange(t0, t1, step_s):
        state.append(sigma_rel * np.sqrt(n) * rng.standard_normal())
        del state[:-n]
        noise = float(np.mean(state))
        f = F0 * (1 + rel + noise)
        out += eng.observe_mode(
            float(t), "m", 0, "frequency", f, F0, 0.01 * F0, window_s, fit_sigma=sigma_rel * F0
        )
        out += eng.observe_mode(float(t), "m", 0, "damping", 0.01, 0.01, 1e-3, window_s)
    eng._test_noise = state  # type: ignore[attr-defined]
    return out


def test_cusum_stationary_overlapping_windows_raise_nothing(db: AlarmDB) -> None:
    rng = np.random.default_rng(20)
    for seed in range(3):
        eng = AlarmEngine(db, f"s{seed}", CU)
        assert _feed_w(eng, 0, 4 * 7200, 0.0, rng) == []
        assert eng.tracking_status("m", 0) == (True, None)


def test_cusum_step_fires_within_a_window_and_resolves(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", CU)
    rng = np.random.default_rng(21)
    _feed_w(eng, 0, 1800, 0.0, rng)
    changes = _feed_w(eng, 1800, 2400, 0.01, rng)  # +1 %: ten per-window sigmas
    states = [a.state for a in changes]
    assert states[:2] == ["pending", "firing"]
    pending, fired = changes[0], changes[1]
    assert fired.fired_s is not None
    assert fired.fired_s - pending.since_s >= 30.0  # one more estimate above h
    assert fired.fired_s - 1800 <= 300.0  # within one window of the step
    assert fired.reference == pytest.approx(F0)
    lim = eng.limits("m", 0, "frequency", F0)
    assert lim is not None
    assert lim["MINOR"][0] < F0 < lim["MINOR"][1] < F0 * 1.01
    back = _feed_w(eng, 2400, 3600, 0.0, rng)
    assert [a.state for a in back] == ["resolved"]
    assert back[0].id == fired.id
    assert back[0].since_s - 2400 <= 300.0 + 60.0


def test_cusum_drift_of_three_sigma_is_found_by_accumulation(db: AlarmDB) -> None:
    """A shift below any single-window threshold still fires: the CUSUM adds up windows."""
    th = Thresholds(reference_period_s=1500, design_shift=0.003)
    eng = AlarmEngine(db, "s", th)
    rng = np.random.default_rng(22)
    _feed_w(eng, 0, 1800, 0.0, rng)
    changes = _feed_w(eng, 1800, 1800 + 6 * 3600, 0.003, rng)
    fired = [a for a in changes if a.state == "firing"]
    assert fired
    assert fired[0].severity == "MINOR"
    z = [abs(a.value / F0 - 1) / 1e-3 for a in fired]
    assert min(z) < 6  # no single window needed to be far out


def test_cusum_isolated_outlier_window_is_ignored(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", CU)
    rng = np.random.default_rng(23)
    _feed_w(eng, 0, 1800, 0.0, rng)
    out = []
    for t in np.arange(1800, 3600, 30.0):
        rel = 0.1 if t == 2400 else 1e-3 * rng.standard_normal() / 3
        out += eng.observe_mode(
            float(t), "m", 0, "frequency", F0 * (1 + rel), F0, 0.01 * F0, 300.0, fit_sigma=1e-3 * F0
        )
    assert [a.state for a in out if a.state == "firing"] == []


def test_cusum_untracked_mode_says_why(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", CU)
    assert eng.tracking_status("m", 0)[0] is False
    rng = np.random.default_rng(24)
    for t in np.arange(0, 3600, 30.0):
        rel = 0.05 if t > 2000 else 0.0
        f = F0 * (1 + rel + 1e-3 * rng.standard_normal())
        eng.observe_mode(float(t), "m", 0, "frequency", f, F0, 1e-3 * F0, 300.0, fit_sigma=1e-4)
        eng.observe_mode(float(t), "m", 0, "damping", 0.0005, 0.005, 1e-4, 300.0)
    tracked, why = eng.tracking_status("m", 0)
    assert not tracked
    assert why is not None
    assert "tracked damping ratio 0.0005" in why
    assert "under 1/3 of the model's 0.005" in why
    assert eng.list() == []
    eng.observe_mode(0.0, "m", 1, "frequency", math.nan, F0, 1e-3, 300.0)
    assert eng.tracking_status("m", 1) == (
        False,
        "the tracker matched no pole to this mode in any window so far",
    )


def test_a_closed_loop_mode_is_tracked_at_its_damping_as_operated(db: AlarmDB) -> None:
    """A damping loop makes the mode 4 times as damped as the open-loop model: still locked.

    The frequency scatter is at the physics limit of the damping as operated, so the mode is
    tracked and a 3 % drift of it fires; the old gate (within 3 times the model's damping)
    called it untracked and never alarmed.
    """
    eng = AlarmEngine(db, "s", CU)
    rng = np.random.default_rng(31)
    z_model, z_op, win = 0.0186, 0.0714, 900.0
    sig = F0 * math.sqrt(z_op / (2 * math.pi * F0 * win))  # the limit as operated
    out = []
    for t in np.arange(0, 9000, 30.0):
        rel = -0.03 if t > 4000 else 0.0
        f = F0 * (1 + rel) + sig * rng.standard_normal()
        out += eng.observe_mode(float(t), "m", 0, "frequency", f, F0, sig, win)
        z = z_op * (1 + 0.2 * rng.standard_normal())
        out += eng.observe_mode(float(t), "m", 0, "damping", z, z_model, 0.2 * z_op, win)
    assert eng.tracking_status("m", 0) == (True, None)
    assert eng.trackable("m", 0)
    assert any(a.state == "firing" and a.kind == "frequency" for a in out)


def test_a_mode_overdamped_as_operated_is_not_tracked(db: AlarmDB) -> None:
    """A loop that overdamps the mode (tracked zeta 0.4) leaves no frequency to alarm on."""
    eng = AlarmEngine(db, "s", CU)
    rng = np.random.default_rng(32)
    for t in np.arange(0, 3600, 30.0):
        f = F0 * (1 + 1e-3 * rng.standard_normal())
        eng.observe_mode(float(t), "m", 0, "frequency", f, F0, 1e-3 * F0, 300.0)
        eng.observe_mode(float(t), "m", 0, "damping", 0.4, 0.02, 1e-2, 300.0)
    tracked, why = eng.tracking_status("m", 0)
    assert not tracked
    assert why is not None
    assert "overdamped as operated" in why


def test_cusum_limits_hold_still_when_the_window_sigma_jitters(db: AlarmDB) -> None:
    """One unit per mode: a fit sigma that varies window to window must not move k and h."""
    eng = AlarmEngine(db, "s", CU)
    rng = np.random.default_rng(25)
    _feed_w(eng, 0, 1800, 0.0, rng)
    seen = []
    for t in np.arange(1800, 3600, 30.0):
        jitter = float(rng.uniform(0.3, 3.0))
        f = F0 * (1 + 3e-4 * rng.standard_normal())
        eng.observe_mode(
            float(t), "m", 0, "frequency", f, F0, 0.01 * F0, 300.0, fit_sigma=jitter * 1e-3 * F0
        )
        lim = eng.limits("m", 0, "frequency", F0)
        assert lim is not None
        seen.append(tuple(lim["MINOR"]))
    assert len(set(seen)) == 1
    assert eng.list() == []


def test_mode_matched_in_few_windows_is_not_tracked(db: AlarmDB) -> None:
    """Many windows, a pole matched in few of them: no benefit of the doubt, no alarms."""
    eng = AlarmEngine(db, "s", CU)
    rng = np.random.default_rng(26)
    out = []
    for i, t in enumerate(np.arange(0, 3600, 30.0)):
        rel = 0.05 if t > 1800 else 0.0
        f = F0 * (1 + rel + 1e-3 * rng.standard_normal()) if i % 6 == 0 else math.nan
        out += eng.observe_mode(float(t), "m", 0, "frequency", f, F0, 1e-3 * F0, 300.0)
        out += eng.observe_mode(float(t), "m", 0, "damping", 0.01, 0.01, 1e-3, 300.0)
    assert not eng.trackable("m", 0)
    tracked, why = eng.tracking_status("m", 0)
    assert not tracked
    assert why is not None
    assert "in only 9 of 51 windows" in why
    assert out == []


def test_before_the_reference_period_a_mode_matched_now_and_then_is_not_tracked(
    db: AlarmDB,
) -> None:
    """A pole matched in 1 window of 5 while the reference period fills is a spike, not a mode."""
    eng = AlarmEngine(db, "s", CU)
    rng = np.random.default_rng(27)
    for i, t in enumerate(np.arange(0, 600, 30.0)):  # 20 windows, well inside the period
        f = F0 * (1 + 1e-3 * rng.standard_normal()) if i % 5 == 0 else math.nan
        eng.observe_mode(float(t), "m", 0, "frequency", f, F0, 1e-3 * F0, 300.0)
        eng.observe_mode(float(t), "m", 1, "frequency", F0 * 1.01, F0 * 1.01, 1e-3, 300.0)
    tracked, why = eng.tracking_status("m", 0)
    assert not tracked
    assert why is not None
    assert "in only 4 of 20 windows so far" in why
    assert eng.tracking_status("m", 1) == (True, None)


def test_an_overdamped_pole_pair_is_never_tracked_nor_alarmed(db: AlarmDB) -> None:
    """A model pair at zeta 1 (noise dynamics) raises no alarm, however its pole moves."""
    eng = AlarmEngine(db, "s", CU)
    rng = np.random.default_rng(25)
    for t in np.arange(0, 5400, 30.0):
        rel = 0.05 if t > 2400 else 0.0  # a 5 % step: fires on a resonance (above)
        f = F0 * (1 + rel + 1e-3 * rng.standard_normal())
        eng.observe_mode(
            float(t), "m", 0, "frequency", f, F0, 1e-3 * F0, 300.0, fit_sigma=1e-3 * F0
        )
        eng.observe_mode(float(t), "m", 0, "damping", 1.0, 1.0, 1e-2, 300.0)
    assert eng.list() == []
    tracked, why = eng.tracking_status("m", 0)
    assert not tracked
    assert why is not None
    assert "overdamped" in why
    assert "1" in why


def test_lifecycle_step_is_pure_and_follows_its_table() -> None:
    from server.services.alarms.lifecycle import TRANSITIONS, AlarmKey, AlarmState, Slot, step

    key = AlarmKey("m", 0, "frequency")
    ids = iter(["a1", "a2"])

    def reading(score: float, severity: str = "MINOR") -> Reading:
        return Reading(score, 4.0, 2.0, severity, score, 1.0, f"score {score}", 60.0)  # type: ignore[arg-type]

    def go(slot: Slot, score: float, t: float, severity: str = "MINOR") -> tuple[Slot, Any]:
        return step(
            slot,
            reading(score, severity),
            t,
            key=key,
            pass_number=1,
            new_id=lambda: next(ids),
            now_utc=lambda: "2026-01-01T00:00:00Z",
        )

    s0, a = go(Slot(), 5.0, 0.0)
    assert a is not None
    assert (a.id, a.state, a.since_s) == ("a1", "pending", 0.0)
    assert go(s0, 5.0, 30.0)[1] is None  # not held yet: nothing changes, nothing is named
    s1, a = go(s0, 5.0, 60.0)
    assert (a.state, a.fired_s, s1.state) == ("firing", 60.0, AlarmState.FIRING)
    assert go(s1, 3.0, 90.0, "MAJOR")[1] is None  # between clear and set: hysteresis
    s2, a = go(s1, 9.0, 90.0, "MAJOR")
    assert (a.state, a.severity, a.since_s) == ("firing", "MAJOR", 60.0)
    s3, a = go(s2, 1.0, 120.0)
    assert a is None  # below clear: the hold starts
    assert s3.below_since == 120.0
    assert go(s3, 3.0, 150.0)[0].below_since is None  # back above clear: it starts again
    s4, a = go(s3, 1.0, 180.0)
    assert (a.state, a.since_s, a.id) == ("resolved", 180.0, "a1")
    _, a = go(s4, 5.0, 200.0)
    assert (a.id, a.state) == ("a2", "pending")  # a new alarm, not the old one again
    # the table names every change; a pending alarm that falls below clear never fired
    assert TRANSITIONS[(AlarmState.PENDING, Level.BELOW, False)] is AlarmState.RESOLVED
    assert (AlarmState.FIRING, Level.BELOW, False) not in TRANSITIONS
