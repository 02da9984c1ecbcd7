"""What the operator sees and does with alarms: ISA-18.2 states, filters and pages, and an
acknowledge and a shelve that keep their word (reason, author, wall-clock duration)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from srv_helpers import model_document, simulate_plant

from server.messages import AlarmInfo, isa_state
from server.services.alarms import AlarmDB, AlarmEngine
from server.services.alarms.query import AlarmQuery, query_alarms, with_suppression

NOW = datetime(2026, 12, 17, 12, 0, 0, tzinfo=UTC)


def _alarm(k: int, **over: Any) -> AlarmInfo:
    d: dict[str, Any] = {
        "id": f"a{k}",
        "model": "m",
        "mode": k % 3,
        "kind": "frequency",
        "state": "firing",
        "severity": "MINOR",
        "since_s": 10.0 * k,
        "fired_s": 10.0 * k,
        "value": 0.51,
        "reference": 0.5,
    }
    return AlarmInfo(**{**d, **over})


def _isa(a: AlarmInfo, now: datetime = NOW) -> str:
    return isa_state(
        state=a.state,
        fired_s=a.fired_s,
        acknowledged=a.acknowledged,
        shelved_until_utc=a.shelved_until_utc,
        suppressed_by=a.suppressed_by,
        now=now,
    )


def test_isa_states_of_the_lifecycle_and_the_operator() -> None:
    firing = _alarm(1)
    assert _isa(firing) == "firing_unacknowledged"
    assert _isa(firing.model_copy(update={"acknowledged": True})) == "firing_acknowledged"
    cleared = firing.model_copy(update={"state": "resolved"})
    assert _isa(cleared) == "cleared_unacknowledged"
    # ISA-18.2: acknowledging a cleared alarm returns it to normal; never fired is normal
    assert _isa(cleared.model_copy(update={"acknowledged": True})) == "normal"
    assert _isa(_alarm(2, state="resolved", fired_s=None)) == "normal"
    assert _isa(_alarm(3, state="pending", fired_s=None)) == "pending"
    until = (NOW + timedelta(minutes=15)).strftime("%Y-%m-%dT%H:%M:%SZ")
    shelved = firing.model_copy(update={"shelved_until_utc": until})
    assert _isa(shelved) == "shelved"
    # the shelve ends on the wall clock, with no event needed
    assert _isa(shelved, NOW + timedelta(minutes=15, seconds=1)) == "firing_unacknowledged"
    assert _isa(firing.model_copy(update={"suppressed_by": "h"})) == "suppressed"
    # a shelve outranks a suppression (the operator's word holds)
    both = shelved.model_copy(update={"suppressed_by": "h"})
    assert _isa(both) == "shelved"


def test_a_firing_model_wide_alarm_suppresses_its_models_mode_alarms() -> None:
    health = _alarm(9, mode=None, kind="observer_health", severity="INVALID")
    other = _alarm(4, model="n")
    got = {a.id: a for a in with_suppression([_alarm(1), health, other])}
    assert got["a1"].suppressed_by == "a9"
    assert got["a1"].isa_state == "suppressed"
    assert got["a9"].suppressed_by is None  # the model-wide alarm itself stands
    assert got["a4"].suppressed_by is None  # another model's alarm is not concerned
    no_data = _alarm(8, model="*", mode=None, kind="no_data", severity="INVALID")
    assert with_suppression([other, no_data])[0].suppressed_by == "a8"
    cleared = health.model_copy(update={"state": "resolved"})
    assert with_suppression([_alarm(1), cleared])[0].suppressed_by is None


def test_filters_and_pages_newest_first() -> None:
    alarms = [_alarm(k, severity="MAJOR" if k % 2 else "MINOR") for k in range(10)]
    alarms[3] = alarms[3].model_copy(update={"state": "resolved"})
    page, total = query_alarms(alarms, AlarmQuery(severity=frozenset({"MAJOR"})))
    assert total == 5
    assert [a.id for a in page] == ["a1", "a3", "a5", "a7", "a9"]
    page, total = query_alarms(alarms, AlarmQuery(state=frozenset({"cleared_unacknowledged"})))
    assert (total, [a.id for a in page]) == (1, ["a3"])
    page, total = query_alarms(alarms, AlarmQuery(order="newest", offset=2, limit=3))
    assert total == 10
    assert [a.id for a in page] == ["a7", "a6", "a5"]
    page, _ = query_alarms(alarms, AlarmQuery(mode=frozenset({0}), kind=frozenset({"frequency"})))
    assert [a.id for a in page] == ["a0", "a3", "a6", "a9"]
    # a later pass comes first however early in its pass it was raised
    late = _alarm(20, since_s=1.0, pass_number=2)
    page, _ = query_alarms([*alarms, late], AlarmQuery(order="newest", limit=1))
    assert page[0].id == "a20"


def test_an_alarm_keeps_its_first_time_across_a_loop(tmp_path: Path) -> None:
    db = AlarmDB(tmp_path / "alarms.sqlite")
    eng = AlarmEngine(db, "s")
    for t in range(0, 1200, 10):
        eng.observe_data(float(t), t < 50)
    [a] = [x for x in eng.list() if x.state == "firing"]
    raised = a.raised_s
    assert raised is not None
    assert raised < a.since_s  # raised pending, then fired later
    [closed] = eng.new_pass(0.0, "closed: the replay looped")
    assert closed.since_s == 0.0
    assert (closed.raised_s, closed.pass_number) == (raised, 1)
    db.close()
    [again] = AlarmEngine(AlarmDB(tmp_path / "alarms.sqlite"), "s").list()
    assert again.raised_s == raised


def test_shelve_counts_in_wall_clock_time_and_states_the_replay_time(tmp_path: Path) -> None:
    eng = AlarmEngine(AlarmDB(tmp_path / "alarms.sqlite"), "s")
    a = _alarm(1)
    eng.alarms[a.id] = a
    t0 = datetime.now(UTC)
    s = eng.shelve(a.id, author="ada", reason="heater", duration_s=900, replay=(600, 4, 7200))
    until = datetime.fromisoformat(str(s.shelved_until_utc))
    assert until - t0 == pytest.approx(timedelta(seconds=900), abs=timedelta(seconds=2))
    assert s.shelved_until_replay_s == 600 + 900 * 4
    assert s.shelved_until_s is None
    # 15 min at 120x from 1:50:00 of a 2 h recording: past its end, so no replay time
    s = eng.shelve(a.id, author="ada", reason="x", duration_s=900, replay=(6600, 120, 7200))
    assert s.shelved_until_replay_s is None
    assert s.isa_state == "shelved"
    s = eng.shelve(a.id, author="ada", reason="x", duration_s=900, replay=(0, 0, 7200))
    assert s.shelved_until_replay_s is None  # as fast as possible: no honest replay time


# ---------------------------------------------------------------- the routes


@pytest.fixture
def session(client: TestClient) -> Iterator[tuple[str, AlarmEngine]]:
    hub = client.app.state.hub  # type: ignore[attr-defined]
    rec = hub.recordings.add_arrays(
        suspension="WE", sample_rate_hz=10.0, data=simulate_plant(600.0, seed=2), name="t"
    )
    mid = client.post("/api/models", json=model_document()).json()["id"]
    # speed 1 on the fake clock: the replay stays at its start while the test runs
    r = client.post("/api/sessions", json={"recording": rec["id"], "models": [mid], "speed": 1})
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    eng = hub.sessions.get(sid).alarms
    for k in range(14):
        a = _alarm(k, model=mid, severity="MAJOR" if k % 4 == 0 else "MINOR")
        eng.alarms[a.id] = a
    yield sid, eng
    client.delete(f"/api/sessions/{sid}")


def test_ack_stores_the_reason_the_author_and_the_time(
    client: TestClient, session: tuple[str, AlarmEngine]
) -> None:
    sid, _ = session
    r = client.post(
        f"/api/sessions/{sid}/alarms/a4/ack", json={"author": "ada", "reason": "known drift"}
    )
    assert r.status_code == 200, r.text
    got = client.get(f"/api/sessions/{sid}/alarms/a4").json()
    assert (got["acknowledged_by"], got["ack_reason"]) == ("ada", "known drift")
    assert got["isa_state"] == "firing_acknowledged"
    stamp = datetime.fromisoformat(got["acknowledged_utc"])
    assert abs((datetime.now(UTC) - stamp).total_seconds()) < 5
    assert client.get(f"/api/sessions/{sid}/alarms/nope").status_code == 404
    r = client.post(f"/api/sessions/{sid}/alarms/a4/ack", json={"author": "", "reason": "x"})
    assert r.status_code == 422


def test_shelve_route_any_duration_in_wall_clock_time(
    client: TestClient, session: tuple[str, AlarmEngine]
) -> None:
    sid, _ = session
    body = {"author": "ada", "reason": "heater work", "duration_s": 2700}
    t0 = time.time()
    r = client.post(f"/api/sessions/{sid}/alarms/a1/shelve", json=body)
    assert r.status_code == 200, r.text
    a = r.json()
    assert a["isa_state"] == "shelved"
    end = datetime.fromisoformat(a["shelved_until_utc"]).timestamp()
    assert end - t0 == pytest.approx(2700, abs=3)
    # 45 min at speed 1 is past the end of the 10 min recording: no replay time is claimed
    assert a["shelved_until_replay_s"] is None
    a = client.post(f"/api/sessions/{sid}/alarms/a1/shelve", json={**body, "duration_s": 90})
    assert a.json()["shelved_until_replay_s"] == pytest.approx(90, abs=5)
    bad = client.post(f"/api/sessions/{sid}/alarms/a1/shelve", json={**body, "duration_s": 0})
    assert bad.status_code == 422
    listed = client.get(f"/api/sessions/{sid}/alarms", params={"state": "shelved"}).json()
    assert [x["id"] for x in listed] == ["a1"]


def test_alarm_list_filters_and_pages(client: TestClient, session: tuple[str, AlarmEngine]) -> None:
    sid, _ = session
    url = f"/api/sessions/{sid}/alarms"
    r = client.get(url)
    assert r.headers["x-total-count"] == "14"
    assert [a["id"] for a in r.json()] == [f"a{k}" for k in range(14)]  # oldest first
    r = client.get(url, params={"severity": "MAJOR", "order": "newest"})
    assert [a["id"] for a in r.json()] == ["a12", "a8", "a4", "a0"]
    r = client.get(url, params={"mode": [1, 2], "offset": 2, "limit": 3})
    assert r.headers["x-total-count"] == str(sum(1 for k in range(14) if k % 3))
    assert [a["id"] for a in r.json()] == ["a4", "a5", "a7"]
    r = client.get(url, params={"state": ["firing_unacknowledged"], "kind": "frequency"})
    assert r.headers["x-total-count"] == "14"
    for bad in ({"limit": 0}, {"limit": 1001}, {"state": "burning"}, {"offset": -1}):
        assert client.get(url, params=bad).status_code == 422, bad
    assert client.get("/api/sessions/nope/alarms").status_code == 404
