"""What a dashboard sees of a stream: lost frames made good, warming-up modes, coalescing, passes.

The sessions here are replayed at speed 0 in-process with a client that is registered but
never read (a stalled tab), so what it would receive is exactly its queue.
"""

from __future__ import annotations

import json
import sqlite3
import time
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient
from srv_helpers import model_document, simulate_document, simulate_plant, three_mode_document

from server.app import create_app
from server.messages import HsvMessage, ModeSample, ModesMessage, dump, message_adapter
from server.services.alarms import AlarmDB, AlarmEngine, Thresholds
from server.services.fanout import Client, Fanout
from server.settings import Settings


def _modes(seq: int, t: float) -> ModesMessage:
    sample = ModeSample(index=0, reference_frequency_hz=0.5, reference_damping_ratio=0.02)
    return ModesMessage(seq=seq, t=t, model="m", modes=[sample])


def test_lost_frames_are_followed_by_the_newest_modes_at_the_last_lost_seq() -> None:
    fan = Fanout("s", max_clients=2, queue_frames=3)
    c = fan.add()
    seq = fan.next_seq()
    fan.latest["modes/m"] = _modes(seq, 1.0)
    fan.publish_text(dump(fan.latest["modes/m"]))
    for i in range(6):  # hsv frames push the modes frame out of the full queue
        seq = fan.next_seq()
        fan.publish_text(dump(HsvMessage(seq=seq, t=2.0 + i, model="m", values=[1.0])))
    out = [message_adapter.validate_json(t) for t in c.take("s", 7.0, fan.latest)]
    assert [f.type for f in out] == ["dropped", "modes", "hsv", "hsv", "hsv"]
    assert (out[0].first_seq, out[0].last_seq, out[0].count) == (1, 4, 4)
    assert out[1].t == 1.0
    # stamped with the last lost seq: the stream's numbers never go back, no new gap
    assert [f.seq for f in out] == [4, 4, 5, 6, 7]
    # nothing lost since: nothing sent again
    seq = fan.next_seq()
    fan.publish_text(dump(HsvMessage(seq=seq, t=9.0, model="m", values=[1.0])))
    assert [json.loads(t)["type"] for t in c.take("s", 9.0, fan.latest)] == ["hsv"]


def test_a_newest_modes_frame_still_queued_is_not_sent_twice() -> None:
    fan = Fanout("s", max_clients=2, queue_frames=3)
    c = fan.add()
    for i in range(5):
        seq = fan.next_seq()
        fan.publish_text(dump(HsvMessage(seq=seq, t=float(i), model="m", values=[1.0])))
    seq = fan.next_seq()
    fan.latest["modes/m"] = _modes(seq, 5.0)
    fan.publish_text(dump(fan.latest["modes/m"]))
    types = [json.loads(t)["type"] for t in c.take("s", 5.0, fan.latest)]
    assert types == ["dropped", "hsv", "hsv", "modes"]


def _replay(
    settings: Settings,
    *,
    duration_s: float = 600.0,
    louder_after_s: float | None = None,
    doc: dict[str, Any] | None = None,
) -> tuple[Any, Client, str]:
    """Replay at speed 0 with a stalled client; return the finished session and the client.

    ``louder_after_s``: the sensors' signals are 5 times larger from then on (the observer's
    innovations grow 25-fold in NIS: an observer-health alarm). ``doc``: the model, and the
    plant the data come from (default :func:`model_document`, :func:`simulate_plant`).
    """
    data = (
        simulate_plant(duration_s, seed=2) if doc is None else simulate_document(doc, duration_s, 4)
    )
    if louder_after_s is not None:
        k = int(louder_after_s * 10.0)
        for name in ("xLvdt", "zLvdt"):
            data[name][k:] *= 5.0
    with TestClient(create_app(settings)) as c:
        hub = c.app.state.hub  # type: ignore[attr-defined]
        rec = hub.recordings.add_arrays(suspension="WE", sample_rate_hz=10.0, data=data, name="t")[
            "id"
        ]
        mid = c.post("/api/models", json=model_document() if doc is None else doc).json()["id"]
        body = {"recording": rec, "models": [mid], "speed": 1}
        sid = c.post("/api/sessions", json=body).json()["id"]
        ctl = f"/api/sessions/{sid}/control"
        c.post(ctl, json={"action": "pause"})  # at once: no tracking window has filled
        sess = hub.sessions.get(sid)
        client = sess.fanout.add()
        c.post(ctl, json={"action": "seek", "position_s": 0})
        c.post(ctl, json={"action": "speed", "speed": 0})
        c.post(ctl, json={"action": "play"})
        t0 = time.monotonic()
        while c.get(f"/api/sessions/{sid}").json()["state"] != "finished":
            assert time.monotonic() - t0 < 60, "the replay did not finish"
            time.sleep(0.02)
        return sess, client, mid


def test_a_stalled_client_ends_with_the_sessions_newest_modes(settings: Settings) -> None:
    s = settings.model_copy(update={"client_queue_frames": 2, "frame_interval_s": 0.0})
    sess, client, mid = _replay(s)
    frames = [
        message_adapter.validate_json(t) for t in client.take(sess.id, 0.0, sess.fanout.latest)
    ]
    assert frames[0].type == "dropped"
    modes = [f for f in frames if f.type == "modes"]
    health = [f for f in frames if f.type == "health"]
    assert modes, "the newest modes frame was among the lost ones and was not sent again"
    assert modes[-1].t == sess.dispatch.latest_modes[mid].t == sess.position_s
    assert health
    assert health[-1].t == sess.dispatch.latest_health[mid].t
    seqs = [f.seq for f in frames]
    assert seqs == sorted(seqs)


def test_modes_warm_up_until_the_first_window_is_full(settings: Settings) -> None:
    s = settings.model_copy(update={"client_queue_frames": 100_000, "frame_interval_s": 0.0})
    sess, client, _ = _replay(s)
    frames = [message_adapter.validate_json(t) for t in client.take(sess.id, 0.0)]
    rows = [(f.t, m) for f in frames if f.type == "modes" for m in f.modes]
    assert rows
    warm = sess.worker.cfg.tracking_min_window_s  # 120 s: the least tracking window
    for t, m in rows:
        if m.tracking_state == "warming_up":
            assert m.tracked is False  # backwards compatible: not (yet) tracked
            assert m.warmup_left_s == max(0.0, warm - t)
        else:
            assert m.warmup_left_s is None
            assert m.tracked == (m.tracking_state == "tracked")
    first = {m.index: t for t, m in reversed(rows) if m.tracking_state != "warming_up"}
    assert set(first) == {0, 1}
    assert all(t >= warm - 1.0 for t in first.values())  # no estimate before a full window
    last = [m for t, m in rows if t == rows[-1][0]]
    assert next(m for m in last if m.index == 0).tracking_state == "tracked"  # the 0.5 Hz mode


def test_modes_and_health_are_coalesced_without_gaps_or_lost_alarms(settings: Settings) -> None:
    runs = {}
    for interval in (0.0, 30.0):
        s = settings.model_copy(
            update={"client_queue_frames": 100_000, "frame_interval_s": interval}
        )
        sess, client, mid = _replay(s, louder_after_s=350.0)
        frames = [message_adapter.validate_json(t) for t in client.take(sess.id, 0.0)]
        seqs = [f.seq for f in frames]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # no gap: nothing lost
        by_type: dict[str, list[Any]] = {}
        for f in frames:
            by_type.setdefault(f.type, []).append(f)
        # the newest rows always arrive (a status frame sends what is held)
        assert by_type["modes"][-1].t == sess.dispatch.latest_modes[mid].t == sess.position_s
        assert by_type["health"][-1].t == sess.dispatch.latest_health[mid].t
        runs[interval] = by_type
    full, coalesced = runs[0.0], runs[30.0]
    assert len(coalesced["modes"]) < len(full["modes"]) / 2
    assert len(coalesced["health"]) < len(full["health"]) / 2
    # every alarm transition and every trend frame still arrives
    key = [(f.alarm.kind, f.alarm.mode, f.alarm.state, f.t) for f in full["alarm"]]
    assert ("observer_health", None, "firing") in {k[:3] for k in key}
    assert key == [(f.alarm.kind, f.alarm.mode, f.alarm.state, f.t) for f in coalesced["alarm"]]
    assert len(coalesced["trend"]) == len(full["trend"])


TH = Thresholds(reference_period_s=0.0, hold_s=0.0)


def test_each_pass_numbers_its_alarms_and_a_restart_goes_on(tmp_path: Path) -> None:
    db = AlarmDB(tmp_path / "alarms.sqlite")
    eng = AlarmEngine(db, "s", TH)
    first = eng.observe_data(10.0, False)
    assert [a.pass_number for a in first] == [1]
    assert first[0].since_utc is not None
    assert first[0].since_utc.endswith("Z")
    closed = eng.new_pass(0.0, "closed: the replay looped")
    assert [(a.state, a.pass_number) for a in closed] == [("resolved", 1)]
    assert eng.new_pass(0.0, "again, before any data") == []  # a pass without data
    second = eng.observe_data(10.0, False)
    assert [(a.since_s, a.pass_number) for a in second] == [(10.0, 2)]
    db.close()
    db = AlarmDB(tmp_path / "alarms.sqlite")  # the server restarted
    eng = AlarmEngine(db, "s", TH)
    assert sorted(a.pass_number for a in eng.list()) == [1, 2]
    assert eng.pass_number == 3
    db.close()


def test_an_older_alarm_file_keeps_its_history(tmp_path: Path) -> None:
    path = tmp_path / "alarms.sqlite"
    con = sqlite3.connect(str(path))
    con.execute(
        "CREATE TABLE alarms (id TEXT PRIMARY KEY, session TEXT, model TEXT,"
        " mode INTEGER, kind TEXT, state TEXT, severity TEXT, since_s REAL, fired_s REAL,"
        " value REAL, reference REAL, acknowledged INTEGER, acknowledged_by TEXT,"
        " shelved_until_s REAL, shelved_by TEXT, shelve_reason TEXT, message TEXT,"
        " ack_reason TEXT, updated REAL DEFAULT (julianday('now')))"
    )
    con.execute(
        "INSERT INTO alarms (id, session, model, mode, kind, state, severity, since_s,"
        " fired_s, value, reference, acknowledged, message) VALUES"
        " ('a1', 's', 'm', 0, 'frequency', 'resolved', 'MINOR', 5.0, 4.0, 0.51, 0.5, 1, 'old')"
    )
    con.commit()
    con.close()
    db = AlarmDB(path)
    (old,) = db.load("s")
    assert (old.id, old.pass_number, old.since_utc, old.message) == ("a1", 1, None, "old")
    eng = AlarmEngine(db, "s", TH)
    assert eng.pass_number == 2
    new = eng.observe_data(1.0, False)
    assert [a.pass_number for a in new] == [2]
    assert {a.id for a in AlarmDB(path).load("s")} == {"a1", new[0].id}
    db.close()


def test_after_a_seek_modes_warm_up_again_without_their_old_estimates(
    settings: Settings,
) -> None:
    s = settings.model_copy(update={"client_queue_frames": 100_000, "frame_interval_s": 0.0})
    data = simulate_plant(900.0, seed=2)
    with TestClient(create_app(s)) as c:
        hub = c.app.state.hub  # type: ignore[attr-defined]
        rec = hub.recordings.add_arrays(suspension="WE", sample_rate_hz=10.0, data=data, name="t")[
            "id"
        ]
        mid = c.post("/api/models", json=model_document()).json()["id"]
        sid = c.post("/api/sessions", json={"recording": rec, "models": [mid], "speed": 0}).json()[
            "id"
        ]
        ctl = f"/api/sessions/{sid}/control"
        sess = hub.sessions.get(sid)
        t0 = time.monotonic()
        while sess.position_s < 450.0:  # every mode tracked by then (120 s windows)
            assert time.monotonic() - t0 < 60, "the replay did not reach 450 s"
            time.sleep(0.01)
        c.post(ctl, json={"action": "pause"})
        before = {m.index: m for m in sess.dispatch.latest_modes[mid].modes}
        assert before[0].tracking_state == "tracked"
        assert before[0].frequency_hz is not None
        client = sess.fanout.add()
        c.post(ctl, json={"action": "seek", "position_s": 100.0})
        c.post(ctl, json={"action": "play"})
        while c.get(f"/api/sessions/{sid}").json()["state"] != "finished":
            assert time.monotonic() - t0 < 90, "the replay did not finish"
            time.sleep(0.02)
    frames = [message_adapter.validate_json(t) for t in client.take(sess.id, 0.0)]
    rows = [(f.t, m) for f in frames if f.type == "modes" and f.model == mid for m in f.modes]
    warm = sess.worker.cfg.tracking_min_window_s
    early = [(t, m) for t, m in rows if 100.0 <= t < 100.0 + warm - 1.0]
    assert early, "no modes frame while the window refilled"
    for t, m in early:  # the estimates from 450 s are not shown as this stretch's
        assert m.tracking_state == "warming_up", (t, m)
        assert m.tracked is False
        assert m.frequency_hz is None
        assert m.warmup_left_s == 100.0 + warm - t
        assert "after a seek" in (m.untracked_reason or "")
    last = {m.index: m for t, m in rows if t == rows[-1][0]}
    assert last[0].tracking_state == "tracked"  # the 0.5 Hz mode is tracked again
    assert last[0].frequency_hz is not None


def test_a_shadowed_mode_is_untracked_with_its_reason_from_the_start(settings: Settings) -> None:
    s = settings.model_copy(update={"client_queue_frames": 100_000, "frame_interval_s": 0.0})
    sess, client, _ = _replay(s, duration_s=300.0, doc=three_mode_document(2e-3, (0.5, 0.53, 0.56)))
    frames = [message_adapter.validate_json(t) for t in client.take(sess.id, 0.0)]
    rows = [m for f in frames if f.type == "modes" for m in f.modes]
    middle = [m for m in rows if 0.52 < m.reference_frequency_hz < 0.54]
    assert middle
    for m in middle:  # never "warming up": it will never have an estimate
        assert m.tracking_state == "untracked"
        assert m.tracked is False
        assert "response to the actuators" in (m.untracked_reason or "")
        assert m.frequency_hz is None
    last = {round(m.reference_frequency_hz, 2): m for m in rows[-3:]}
    assert last[0.5].tracking_state == last[0.56].tracking_state == "tracked"
