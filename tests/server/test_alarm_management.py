"""Alarm management (EEMUA 191, ISA-18.2): episodes, chattering, health delays, statistics."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from srv_helpers import model_document, simulate_plant

from server.messages import AlarmInfo
from server.services.alarms import AlarmDB, AlarmEngine, Reading, Thresholds, alarm_stats
from server.services.alarms.lifecycle import CHATTER_WINDOW_S, AlarmKey

FAST = Thresholds(hold_s=10.0)  # no-data on- and off-delay of 10 s: cycles of 40 s


@pytest.fixture
def db(tmp_path: Path) -> AlarmDB:
    return AlarmDB(tmp_path / "alarms.sqlite")


def _gap(eng: AlarmEngine, t: float, gap_s: float, data_s: float) -> float:
    """No data for ``gap_s`` then data for ``data_s``, a block every 10 s; return the end."""
    for dt in range(0, int(gap_s), 10):
        eng.observe_data(t + dt, False)
    t += gap_s
    for dt in range(0, int(data_s), 10):
        eng.observe_data(t + dt, True)
    return t + data_s


# ---------------------------------------------------------------- episodes, not rows
def test_pending_blips_are_episodes_of_one_alarm_not_rows(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", Thresholds(hold_s=60.0))
    t = 0.0
    for _ in range(40):  # 10 s without data, then data: pending, resolved, never firing
        t = _gap(eng, t, 10.0, 30.0)
    rows = eng.list()
    assert len(rows) == 1
    [a] = rows
    assert (a.kind, a.state, a.fired_s, a.episodes) == ("no_data", "resolved", None, 40)
    assert db.load("s") == rows  # the table has the one row too, with its count


def test_a_blip_after_an_alarm_fired_opens_a_new_row(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", Thresholds(hold_s=60.0))
    t = _gap(eng, 0.0, 100.0, 100.0)  # fires (100 s > 60 s on-delay), then clears
    [fired] = eng.list()
    assert fired.fired_s is not None
    assert fired.state == "resolved"
    for _ in range(5):
        t = _gap(eng, t, 10.0, 30.0)
    fired_again, blips = eng.list()
    assert fired_again == fired  # the alarm that fired keeps its record
    assert (blips.fired_s, blips.episodes) == (None, 5)


def test_a_new_pass_starts_its_own_row(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", Thresholds(hold_s=60.0))
    _gap(eng, 0.0, 10.0, 30.0)
    eng.new_pass(0.0, "looped")
    _gap(eng, 0.0, 10.0, 30.0)
    assert [(a.pass_number, a.episodes) for a in eng.list()] == [(1, 1), (2, 1)]


# ---------------------------------------------------------------- chattering
def test_three_fire_clear_cycles_in_ten_minutes_latch_until_acknowledged(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", FAST)
    t = 0.0
    for _ in range(2):
        t = _gap(eng, t, 20.0, 30.0)  # fires after 10 s, clears 10 s after data is back
    first, second = eng.list()
    assert first.state == second.state == "resolved"
    assert not first.chattering
    assert not second.chattering
    t = _gap(eng, t, 20.0, 30.0)  # the third cycle within 10 min: chattering, latched
    third = eng.list()[-1]
    assert (third.state, third.chattering) == ("firing", True)
    assert "latched" in third.message
    for _ in range(4):  # it goes on chattering: episodes on the latched alarm, no rows
        t = _gap(eng, t, 20.0, 30.0)
    t = _gap(eng, t, 0.0, 3600.0)  # an hour of data: still latched, not acknowledged
    assert len(eng.list()) == 3
    latched = eng.list()[-1]
    assert (latched.state, latched.episodes) == ("firing", 5)
    eng.acknowledge(latched.id, author="op")
    [done] = eng.observe_data(t, True)
    assert (done.id, done.state, done.chattering) == (latched.id, "resolved", True)
    assert db.load("s")[-1].chattering


def test_a_latched_alarm_acknowledged_while_its_condition_is_on_resolves_when_clear(
    db: AlarmDB,
) -> None:
    eng = AlarmEngine(db, "s", FAST)
    t = 0.0
    for _ in range(3):
        t = _gap(eng, t, 20.0, 30.0)
    latched = eng.list()[-1]
    for dt in range(0, 30, 10):  # the condition comes back; the operator acknowledges
        eng.observe_data(t + dt, False)
    eng.acknowledge(latched.id, author="op")
    assert eng.observe_data(t + 30, False) == []
    assert eng.observe_data(t + 40, True) == []  # below clear, not yet for the off-delay
    [done] = eng.observe_data(t + 50, True)
    assert done.state == "resolved"


def test_three_cycles_spread_over_more_than_ten_minutes_do_not_chatter(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", FAST)
    t = 0.0
    for _ in range(3):
        t = _gap(eng, t, 20.0, CHATTER_WINDOW_S / 2)
    assert [(a.state, a.chattering) for a in eng.list()] == [("resolved", False)] * 3


def test_a_latched_alarm_survives_a_restart(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", FAST)
    t = 0.0
    for _ in range(3):
        t = _gap(eng, t, 20.0, 30.0)
    again = AlarmEngine(db, "s", FAST)  # a server restart, same pass going on
    again.pass_number = eng.pass_number
    again._start_s = 0.0
    assert again.observe_data(t, True) == []
    assert again.list()[-1].state == "firing"


# ---------------------------------------------------------------- observer health
def _health(eng: AlarmEngine, t0: float, t1: float, nis: float, block_s: float) -> list[AlarmInfo]:
    out = []
    t = t0
    while t < t1:
        out += eng.observe_health(t, "m", nis)
        t += block_s
    return out


@pytest.mark.parametrize("block_s", [1.0, 10.0, 30.0])
def test_health_blips_shorter_than_the_smoothing_raise_nothing(db: AlarmDB, block_s: float) -> None:
    eng = AlarmEngine(db, "s", Thresholds())
    _health(eng, 0.0, 900.0, 1.0, block_s)  # settles, then calibrated on 1.0
    t = 900.0
    for _ in range(30):  # one block at 100 times the level every two minutes
        eng.observe_health(t, "m", 100.0)
        _health(eng, t + block_s, t + 120.0, 1.0, block_s)
        t += 120.0
    assert eng.list() == []


@pytest.mark.parametrize("block_s", [1.0, 30.0])
def test_health_has_a_deadband(db: AlarmDB, block_s: float) -> None:
    eng = AlarmEngine(db, "s", Thresholds())
    _health(eng, 0.0, 900.0, 1.0, block_s)
    assert _health(eng, 900.0, 4500.0, 3.0, block_s) == []  # between clear (2) and set (4)
    [pend, fire] = _health(eng, 4500.0, 5000.0, 10.0, block_s)
    _health(eng, 5000.0, 6000.0, 3.0, block_s)  # back in the band: stays firing
    assert eng.list()[-1].state == "firing"
    assert pend.state == "pending"
    assert fire.state == "firing"


@pytest.mark.parametrize("block_s", [1.0, 10.0, 30.0])
def test_health_on_and_off_delays_are_session_time(db: AlarmDB, block_s: float) -> None:
    eng = AlarmEngine(db, "s", Thresholds())
    # the observer's start-up transient (1000 times the level) does not set the reference
    _health(eng, 0.0, 300.0, 1000.0, block_s)
    _health(eng, 300.0, 900.0, 1.0, block_s)
    pend, fire = _health(eng, 900.0, 1500.0, 10.0, block_s)
    assert pend.since_s - 900.0 == pytest.approx(60.0, abs=block_s)  # the median turns
    assert fire.fired_s is not None
    assert fire.fired_s - pend.since_s == pytest.approx(120.0, abs=block_s)  # on-delay
    [res] = _health(eng, 1500.0, 2500.0, 1.0, block_s)
    # off-delay: 300 s after the 120 s median went below clear (about 60 s after 1500 s)
    assert res.since_s - 1500.0 == pytest.approx(60.0 + 300.0, abs=2 * block_s)


def test_health_is_suppressed_while_a_mode_alarm_of_its_model_fires(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", Thresholds())
    _health(eng, 0.0, 900.0, 1.0, 10.0)
    freq = Reading(5.0, 1.0, 0.5, "MINOR", 0.49, 0.5, "moved", hold_s=0.0)
    key = AlarmKey("m", 0, "frequency")
    eng._apply(key, freq, 900.0)
    eng._apply(key, freq, 910.0)
    assert eng.list()[-1].state == "firing"
    assert _health(eng, 920.0, 2000.0, 50.0, 10.0) == []  # the model no longer fits
    back = Reading(0.0, 1.0, 0.5, "MINOR", 0.5, 0.5, "back", hold_s=0.0)
    [res] = eng._apply(key, back, 2000.0)
    assert res.state == "resolved"
    pend, _ = _health(eng, 2010.0, 2500.0, 50.0, 10.0)  # no longer a consequence
    assert pend.kind == "observer_health"


def test_damping_is_suppressed_across_a_change_of_the_same_modes_frequency(db: AlarmDB) -> None:
    eng = AlarmEngine(db, "s", Thresholds())
    fkey, dkey = AlarmKey("m", 0, "frequency"), AlarmKey("m", 0, "damping")
    up = Reading(5.0, 1.0, 0.5, "MINOR", 0.49, 0.5, "moved", hold_s=0.0)
    down = Reading(0.0, 1.0, 0.5, "MINOR", 0.5, 0.5, "back", hold_s=0.0)
    wide = Reading(9.0, 6.0, 4.0, "MINOR", 0.2, 0.01, "broad", hold_s=0.0)
    eng._apply(fkey, up, 0.0)
    eng._apply(fkey, up, 30.0)
    [res] = eng._apply(fkey, down, 60.0)
    assert res.state == "resolved"
    assert eng._apply(dkey, eng._suppressed(dkey, wide, 100.0, 160.0), 100.0) == []  # 2 windows
    assert eng._apply(dkey, eng._suppressed(dkey, wide, 400.0, 160.0), 400.0) != []


# ---------------------------------------------------------------- statistics
def _row(mode: int, fired_s: float | None, **kw: object) -> AlarmInfo:
    base: dict[str, object] = {
        "id": f"{mode}-{fired_s}-{kw.get('pass_number', 1)}",
        "model": "m",
        "mode": mode,
        "kind": "frequency",
        "state": "resolved",
        "severity": "MINOR",
        "since_s": (fired_s or 0.0) + 60.0,
        "fired_s": fired_s,
        "value": 0.5,
        "reference": 0.5,
    }
    return AlarmInfo.model_validate({**base, **kw})


def test_alarm_stats_rates_peak_stale_and_bad_actors() -> None:
    rows = [
        _row(0, 100.0),
        _row(0, 200.0),
        _row(0, 300.0, chattering=True),
        _row(1, 5000.0),
        _row(2, None, episodes=40),  # never fired: not an alarm, but 40 episodes
        _row(3, 1000.0, state="firing", since_s=1000.0),
        _row(4, 90000.0, state="firing", since_s=90000.0, pass_number=2),
    ]
    s = alarm_stats(rows, {1: 7200.0, 2: 200000.0}, position_s=180000.0)
    assert s.observed_s == 207200.0
    assert s.alarms == 6
    assert s.per_10min_mean == pytest.approx(6 / (207200.0 / 600.0))
    assert s.per_hour == pytest.approx(6 * s.per_10min_mean)
    assert s.per_10min_peak == 3  # the three of mode 0 within the first 10 min
    assert [a.mode for a in s.chattering] == [0]
    assert [a.mode for a in s.stale] == [3, 4]  # firing since more than 24 h before 180000 s
    assert [(b.mode, b.count, b.episodes) for b in s.bad_actors[:2]] == [(0, 3, 3), (1, 1, 1)]
    assert (s.bad_actors[-1].mode, s.bad_actors[-1].count) == (2, 0)
    assert s.episodes == 3 + 1 + 40 + 1 + 1


def test_alarm_stats_of_history_counts_each_pass_to_its_latest_time() -> None:
    rows = [_row(0, 100.0, pass_number=1), _row(0, 3540.0, pass_number=2)]
    s = alarm_stats(rows, {}, position_s=math.nan)
    assert s.observed_s == (100.0 + 60.0) + (3540.0 + 60.0)
    assert s.stale == []


def _wait_finished(client: TestClient, sid: str) -> None:
    t0 = time.monotonic()
    while client.get(f"/api/sessions/{sid}").json()["state"] != "finished":
        assert time.monotonic() - t0 < 60, "the replay did not finish"
        time.sleep(0.05)


def test_alarm_stats_endpoint_on_a_real_session(client: TestClient) -> None:
    hub = client.app.state.hub  # type: ignore[attr-defined]
    rec = hub.recordings.add_arrays(
        suspension="WE", sample_rate_hz=10.0, data=simulate_plant(600.0, seed=2), name="t"
    )
    mid = client.post("/api/models", json=model_document()).json()["id"]
    body = {"recording": rec["id"], "models": [mid], "speed": 0, "loop": False}
    sid = client.post("/api/sessions", json=body).json()["id"]
    _wait_finished(client, sid)
    r = client.get(f"/api/sessions/{sid}/alarm-stats")
    assert r.status_code == 200
    s = r.json()
    assert s["session"] == sid
    assert 500.0 <= s["observed_s"] <= 600.0  # the blocks it saw, first to last
    before = s["alarms"]
    # the source then drops out three times within ten minutes (the engine of this session)
    eng = hub.sessions.get(sid).alarms
    t = 600.0
    for _ in range(3):
        for dt in range(0, 300, 10):
            eng.observe_data(t + dt, False)
        for dt in range(300, 540, 10):
            eng.observe_data(t + dt, True)
        t += 540.0
    s = client.get(f"/api/sessions/{sid}/alarm-stats").json()
    assert s["alarms"] >= before + 1
    assert s["per_10min_peak"] >= 1
    assert s["per_hour"] == pytest.approx(s["alarms"] / (s["observed_s"] / 3600.0))
    no_data = [b for b in s["bad_actors"] if b["kind"] == "no_data"]
    assert no_data
    assert no_data[0]["model"] == "*"
    assert no_data[0]["mode"] is None
    assert client.get("/api/sessions/nope/alarm-stats").status_code == 404
    schema = client.get("/openapi.json").json()
    op = schema["paths"]["/api/sessions/{session_id}/alarm-stats"]["get"]
    ref = op["responses"]["200"]["content"]["application/json"]["schema"]["$ref"]
    assert ref.endswith("/AlarmStats")
