"""The dashboard reads exactly the websocket messages of the pinned schema, and nothing else.

Frames are built with the server's own pydantic models (``server.messages``) and serialised
as the server sends them; the page's modules (``api.js`` decodes, ``frames.js`` reduces) are
imported in the browser and run on them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from e2e_support import Page

from server import messages as m
from server.messages_agreement import ModeAgreement

pytestmark = pytest.mark.e2e

SCHEMA = Path(__file__).resolve().parents[1] / "contract" / "messages.schema.json"


def _schema_types() -> set[str]:
    return set(json.loads(SCHEMA.read_text())["discriminator"]["mapping"])


def _sample(index: int, **kw: Any) -> m.ModeSample:
    return m.ModeSample(index=index, reference_frequency_hz=0.5, reference_damping_ratio=0.02, **kw)


def _alarm(**kw: Any) -> m.AlarmInfo:
    base: dict[str, Any] = {
        "id": "a1",
        "model": "m",
        "mode": 0,
        "kind": "frequency",
        "state": "firing",
        "severity": "MINOR",
        "since_s": 5.0,
        "fired_s": 5.0,
        "value": 0.51,
        "reference": 0.5,
    }
    return m.AlarmInfo(**(base | kw))


def _one_of_each() -> dict[str, str]:
    """One frame of every message type, as the server writes it (``messages.dump``)."""
    cm = m.ComplexMatrix(re=[[[1.0, 0.0]]], im=[[[0.0, 1.0]]])
    frames: list[Any] = [
        m.StatusMessage(
            t=3.0,
            session="s1",
            state="paused",
            position_s=3.0,
            duration_s=60.0,
            speed=10.0,
            models=["m"],
        ),
        m.ModesMessage(
            t=3.0,
            session="s1",
            model="m",
            modes=[_sample(0, amplitude=2.0, frequency_hz=0.51, damping_ratio=0.021)],
        ),
        m.BodeMessage(
            t=3.0,
            session="s1",
            model="m",
            freq_hz=[0.1, 1.0],
            inputs=["xCorr"],
            outputs=["xLvdt"],
            model_response=cm,
            measured_response=cm,
            coherence=[[[0.9, 0.8]]],
            modal_response=cm,
        ),
        m.HsvMessage(t=3.0, session="s1", model="m", values=[3.0, 2.0, 1.0]),
        m.AlarmMessage(t=3.0, session="s1", alarm=_alarm()),
        m.TrendMessage(
            t=3.0,
            session="s1",
            resolution="1s",
            series={
                "m/0/amplitude": [m.TrendPoint(t_s=1.0, min=1.0, mean=2.0, max=3.0, n=5)],
                "m/0/frequency_hz": [m.TrendPoint(t_s=1.0, min=0.5, mean=0.51, max=0.52, n=1)],
                "m/nis": [m.TrendPoint(t_s=1.0, min=2.0, mean=3.0, max=4.0, n=5)],
            },
        ),
        m.HealthMessage(
            t=3.0, session="s1", model="m", nis=float("nan"), nis_expected=3.0, ok=False
        ),
        m.DroppedMessage(t=3.0, session="s1", count=4, first_seq=7, last_seq=10),
        m.AgreementMessage(
            t=3.0,
            session="s1",
            model="m+a",
            lvdt_model="m",
            acc_model="a",
            k_sigma=3.0,
            modes=[
                ModeAgreement(
                    lvdt_mode=0,
                    acc_mode=0,
                    reference_frequency_hz=0.5,
                    state="agree",
                    amplitude_ratio=1.01,
                    amplitude_sigmas=0.3,
                )
            ],
        ),
    ]
    out = {f.type: m.dump(f) for f in frames}
    assert set(out) == _schema_types()  # this test's own frames cover the schema
    return out


def test_the_reducer_handles_every_schema_message_type_and_nothing_else(dashboard: Page) -> None:
    got = dashboard.page.evaluate(
        """async (texts) => {
        const { decodeFrame, FRAME_TYPES } = await import("/js/api.js");
        const { reduce, HANDLERS } = await import("/js/frames.js");
        const { createState } = await import("/js/state.js");
        const state = createState();
        state.session = { id: "s1", state: "playing", position_s: 0, duration_s: 60,
                          speed: 10, models: ["m"], joined: false };
        state.history = { resolution: "1s", series: new Map() };
        const changes = {};
        for (const [type, text] of Object.entries(texts)) {
            const c = reduce(state, decodeFrame(JSON.parse(text)));
            changes[type] = { dirty: c.dirty, effects: c.effects.map((e) => e.kind) };
        }
        const thrown = (fn) => {
            try { fn(); return null; } catch (e) { return e.message; }
        };
        const refused = (f) => thrown(() => decodeFrame(f));
        const noHandler = thrown(() => reduce(state, { type: "summary", t: 1 }));
        const row = state.modeRows.get("m:0");
        const bode = state.bode.get("m");
        const trend = state.history.series.get("m:0");
        return {
            decoders: [...FRAME_TYPES].sort(), handlers: Object.keys(HANDLERS).sort(), changes,
            session: [state.session.state, state.session.speed, state.session.position_s],
            row: [row.frequency_hz, row.amplitude, row.tracked, row.t],
            buffer: state.buffers.get("m:0").t_s,
            bode: [bode.measured.magnitude[0][0], bode.measured.phase_deg[0][0],
                   bode.coherence[0][0], bode.modal_freq_hz],
            hsv: state.hsv.get("m").values,
            alarm: [state.alarms.get("a1").severity, state.alarms.get("a1").pass_number],
            trend: [trend.t_s, trend.amplitude, trend.frequency_hz, trend.band.amplitude.max,
                    [...state.history.series.keys()]],
            health: [state.health.get("m").ok, state.health.get("m").nis],
            dropped: state.dropped,
            agreement: state.agreement.get("m+a").modes[0].state,
            unknown: refused({ v: 1, type: "summary", t: 1, seq: 1, session: "s1", models: [] }),
            version: refused({ v: 2, type: "hsv", t: 1, seq: 1, session: "s1", model: "m",
                               values: [] }),
            noHandler,
        };
    }""",
        _one_of_each(),
    )
    types = sorted(_schema_types())
    assert got["decoders"] == types
    assert got["handlers"] == types
    # What each frame changed in the state, and what it asked of the page.
    assert got["session"] == ["paused", 10, 3]
    assert got["row"] == [0.51, 2, True, 3]
    assert got["agreement"] == "agree"
    assert got["buffer"] == [3]
    assert got["bode"] == [[1, 1], [0, 90], [0.9, 0.8], [0.1, 1.0]]
    assert got["hsv"] == [3, 2, 1]
    assert got["alarm"] == ["MINOR", 1]
    assert got["trend"] == [[1], [2], [0.51], [3], ["m:0"]]  # the model-wide NIS series skipped
    assert got["health"] == [False, None]  # NaN arrives as null
    assert got["dropped"] == 4
    assert "refreshAlarms" in got["changes"]["status"]["effects"]  # playing -> paused
    assert got["changes"]["alarm"]["effects"] == ["cue"]
    assert "seed" in got["changes"]["modes"]["effects"]  # the first mode is selected
    assert got["changes"]["trend"]["dirty"] == ["history"]
    # Not the schema's: refused, not guessed at.
    assert got["unknown"] == 'unknown frame type "summary"'
    assert got["version"] == "not a version-1 frame: v=2"
    assert got["noHandler"] == 'no handler for frame type "summary"'


def test_tracking_states_and_alarm_passes_as_api_js_reads_them(dashboard: Page) -> None:
    # A mode whose tracking window still fills is neither tracked nor untracked (the server's
    # `tracked` is false then); an alarm says which pass raised it.
    modes = m.ModesMessage(
        t=30.0,
        model="m",
        modes=[
            _sample(
                0,
                tracked=False,
                tracking_state="warming_up",
                warmup_left_s=90.0,
                untracked_reason="no tracked estimate yet: the mode's window is still filling",
            ),
            _sample(1, tracked=True, tracking_state="tracked", frequency_hz=0.5),
            _sample(2, tracked=False, tracking_state="untracked", untracked_reason="weak"),
            _sample(3, tracked=False, tracking_state="untracked"),
        ],
    )
    alarm = m.AlarmMessage(t=5.0, alarm=_alarm(pass_number=3, since_utc="2026-12-13T20:00:00Z"))
    got = dashboard.page.evaluate(
        """async ([modes, alarm]) => {
        const { decodeFrame } = await import("/js/api.js");
        const f = decodeFrame(JSON.parse(modes));
        const a = decodeFrame(JSON.parse(alarm)).alarm;
        return {
            rows: f.rows.map((r) => [r.index, r.tracked, r.warming_up, r.warmup_left_s,
                                     r.untracked_reason, r.frequency_hz]),
            alarm: [a.pass_number, a.since_utc],
        };
    }""",
        [m.dump(modes), m.dump(alarm)],
    )
    assert got["rows"] == [
        [0, None, True, 90, None, None],
        [1, True, False, None, None, 0.5],
        [2, False, False, None, "weak", None],
        [3, False, False, None, "not tracked", None],
    ]
    assert got["alarm"] == [3, "2026-12-13T20:00:00Z"]
