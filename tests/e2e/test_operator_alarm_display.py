"""The operator's alarm display (issue 15) in real chromium against the real server.

ISA-18.2 states each with its own shape and word, in the order firing, then cleared and
unacknowledged, newest first within a severity; a click or Enter opens the mode's trend;
model-wide alarms once, at the model; the history's filters and pages; one whole operator
task with the keyboard alone; a shelve stated in both clocks. (The wall layout at 2560x1440 is
test_wall_layout.py's.)

Alarms in many states at once are injected into the session's real websocket (Playwright's
``route_web_socket``) as frames built with the server's own pydantic models, so their ISA
state is the server's computation; the keyboard task and the shelve act on real alarms that a
drift in the recording raises.
"""

from __future__ import annotations

import json
import re
import tempfile
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import pytest
from e2e_support import Page, PlantSetup, Server, close_tab, plant_setup, start_session

from server import messages as m

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

# Screenshots of the three sizes go outside the repository (the closing note describes them).
SHOTS = Path(tempfile.gettempdir()) / "modescope-alarm-shots"


@pytest.fixture(scope="module", autouse=True)
def _shots() -> None:
    SHOTS.mkdir(exist_ok=True)


@pytest.fixture(scope="module")
def setup(server: Server, tmp_path_factory: pytest.TempPathFactory) -> Iterator[PlantSetup]:
    yield from plant_setup(server, tmp_path_factory.mktemp("ops-recordings"), "e2e ops")


@pytest.fixture
def tab(dashboard: Page) -> Iterator[Page]:
    yield dashboard
    close_tab(dashboard)


def _relay(page: Any) -> list[Any]:
    """Pass the server's frames through and keep the socket to inject more."""
    sockets: list[Any] = []

    def relay(ws: Any) -> None:
        ws.connect_to_server()
        sockets.append(ws)

    page.route_web_socket(re.compile(r"/ws/sessions/"), relay)
    return sockets


def _utc(dt: datetime) -> str:
    return dt.strftime("%Y-%m-%dT%H:%M:%SZ")


def _info(model: str, name: str, **over: Any) -> m.AlarmInfo:
    d: dict[str, Any] = {
        "id": name,
        "model": model,
        "mode": 0,
        "kind": "frequency",
        "state": "firing",
        "severity": "MINOR",
        "since_s": 100.0,
        "fired_s": 100.0,
        "value": 0.51,
        "reference": 0.5,
    }
    return m.AlarmInfo(**{**d, **over})


def _frame(sid: str, a: m.AlarmInfo) -> str:
    return m.dump(m.AlarmMessage(t=a.since_s, session=sid, alarm=a))


def _states(model: str) -> list[m.AlarmInfo]:
    """One alarm per ISA state, and two firing MAJOR ones to check newest first."""
    later = _utc(datetime.now(UTC) + timedelta(hours=2))
    return [
        _info(model, "cleared", state="resolved", severity="MAJOR", since_s=400.0, mode=1),
        _info(model, "fu-old", severity="MAJOR", since_s=50.0),
        _info(model, "fu-minor", since_s=500.0, mode=1),
        _info(model, "fu-new", severity="MAJOR", since_s=300.0, mode=1),
        _info(model, "fa", severity="MAJOR", since_s=350.0, acknowledged=True),
        _info(model, "pend", state="pending", fired_s=None, since_s=450.0),
        _info(model, "shelf", shelved_until_utc=later, shelve_reason="heater", shelved_by="ada"),
        _info(model, "supp", suppressed_by="health", since_s=200.0),
        _info(model, "done", state="resolved", acknowledged=True),
    ]


def _active_order(page: Any) -> list[str]:
    return list(
        page.locator("[data-testid=alarm-active] li[data-alarm]").evaluate_all(
            "(els) => els.map((e) => e.dataset.alarm)"
        )
    )


def test_isa_states_each_a_shape_and_word_firing_first_and_a_click_opens_the_trend(
    tab: Page, setup: PlantSetup
) -> None:
    p = tab.page
    sockets = _relay(p)
    sid = start_session(p, setup.model, setup.steady, "1")
    p.locator(f"[data-testid=mode-table] tr[data-model='{setup.model}']").nth(1).wait_for()
    for a in _states(setup.model):
        sockets[-1].send(_frame(sid, a))
    p.wait_for_function(
        "() => document.querySelectorAll('[data-testid=alarm-active] li[data-alarm]').length === 8"
    )
    # Firing unacknowledged first (MAJOR before MINOR, newest first within MAJOR), then
    # firing acknowledged, cleared unacknowledged, pending, shelved, suppressed; normal is gone.
    assert _active_order(p) == [
        "fu-new",
        "fu-old",
        "fu-minor",
        "fa",
        "cleared",
        "pend",
        "shelf",
        "supp",
    ]
    chips = p.locator("[data-testid=alarm-active] li[data-alarm] .isa").evaluate_all(
        """(els) => els.map((e) => {
            const cs = getComputedStyle(e);
            return {isa: e.dataset.isa, glyph: e.querySelector('.glyph').textContent,
                    word: e.textContent.slice(1).trim(),
                    shape: [cs.borderTopStyle, cs.backgroundImage !== 'none',
                            cs.backgroundColor, cs.fontWeight].join('|')};
        })"""
    )
    by_state = {c["isa"]: c for c in chips}
    assert set(by_state) == {
        "firing_unacknowledged",
        "firing_acknowledged",
        "cleared_unacknowledged",
        "pending",
        "shelved",
        "suppressed",
    }
    # each state its own glyph, word and drawn shape (not colour alone)
    for key in ("glyph", "word", "shape"):
        assert len({c[key] for c in by_state.values()}) == 6, (key, by_state)
    assert by_state["firing_unacknowledged"]["word"] == "firing, unack"
    assert by_state["cleared_unacknowledged"]["word"] == "cleared, unack"
    # the shelved one says until when, on the wall clock
    assert "shelved until" in p.inner_text("li[data-alarm='shelf'] .note")
    # the count puts firing first
    assert p.inner_text("[data-testid=alarm-count]").startswith("4 firing · 1 cleared unacked")
    tab.screenshot("isa-states")
    p.screenshot(path=str(SHOTS / "alarms-1280x800.png"))
    p.set_viewport_size({"width": 1440, "height": 900})
    p.wait_for_timeout(300)
    p.screenshot(path=str(SHOTS / "alarms-1440x900.png"))
    p.set_viewport_size({"width": 1280, "height": 800})

    # One click opens the alarm's mode and its trend; Enter on another row opens its own.
    p.click("li[data-alarm='fu-minor'] .what")
    p.locator(
        f"[data-testid=mode-table] tr.selected[data-model='{setup.model}'][data-mode='1']"
    ).wait_for()
    p.wait_for_function(
        "() => /· mode 1 ·/.test(document.querySelector('#trend-title').textContent)"
    )
    p.focus("li[data-alarm='fu-old']")
    p.keyboard.press("Enter")
    p.wait_for_function(
        "() => /· mode 0 ·/.test(document.querySelector('#trend-title').textContent)"
    )


def test_a_model_wide_alarm_shows_once_at_the_model_not_on_every_mode_row(
    tab: Page, setup: PlantSetup
) -> None:
    p = tab.page
    sockets = _relay(p)
    sid = start_session(p, setup.model, setup.steady, "1")
    rows = p.locator(f"[data-testid=mode-table] tr[data-model='{setup.model}']")
    rows.nth(1).wait_for()
    health = _info(
        setup.model, "health", mode=None, kind="observer_health", severity="INVALID", value=9.0
    )
    sockets[-1].send(_frame(sid, health))
    sockets[-1].send(_frame(sid, _info(setup.model, "own", mode=1, severity="MAJOR")))
    strip = p.locator("[data-testid=model-alarms] [data-alarm='health']")
    strip.wait_for()
    assert p.locator("[data-testid=model-alarms] .model-alarm").count() == 1
    assert "observer health" in strip.inner_text()
    assert "INVALID" in strip.inner_text()
    p.wait_for_function(
        f"""() => document.querySelector(
            "[data-testid=mode-table] tr[data-model='{setup.model}'][data-mode='1']"
        ).dataset.severity === 'MAJOR'"""
    )
    # no mode row carries the model's INVALID badge; mode 1 shows its own alarm only
    sev = rows.evaluate_all("(els) => els.map((e) => e.dataset.severity)")
    assert "INVALID" not in sev, sev
    assert p.locator("[data-testid=mode-table] .sev-INVALID").count() == 0


def _page_body(url: str, total: int) -> list[dict[str, Any]]:
    q = dict(re.findall(r"[?&](offset|limit)=(\d+)", url))
    offset, limit = int(q.get("offset", 0)), int(q.get("limit", 50))
    out = []
    for k in range(offset, min(total, offset + limit)):
        a = _info("hist-model", f"h{k}", since_s=float(10_000 - k), severity="MAJOR")
        out.append(json.loads(a.model_dump_json()))
    return out


def test_history_filters_and_pages_ask_the_server(tab: Page, setup: PlantSetup) -> None:
    p = tab.page
    asked: list[str] = []

    def history(route: Any) -> None:
        url = route.request.url
        asked.append(url)
        route.fulfill(
            status=200,
            headers={"Content-Type": "application/json", "X-Total-Count": "120"},
            body=json.dumps(_page_body(url, 120)),
        )

    p.route(re.compile(r"/api/sessions/[^/]+/alarms\?.*order=newest"), history)
    start_session(p, setup.model, setup.steady, "1")
    p.wait_for_selector("[data-testid=history-count]:text('1–50 of 120')")
    assert p.locator("[data-testid=alarm-history] tbody tr").count() == 50
    assert "offset=0" in asked[-1]
    assert "limit=50" in asked[-1]
    p.click("[data-testid=hf-next]")
    p.wait_for_selector("[data-testid=history-count]:text('51–100 of 120')")
    assert "offset=50" in asked[-1]
    assert p.locator("[data-testid=alarm-history] tbody tr[data-alarm='h50']").count() == 1
    p.click("[data-testid=hf-next]")
    p.wait_for_selector("[data-testid=history-count]:text('101–120 of 120')")
    assert p.is_disabled("[data-testid=hf-next]")
    # a filter asks the server again from the first page
    p.select_option("[data-testid=hf-severity]", "MAJOR")
    p.wait_for_selector("[data-testid=history-count]:text('1–50 of 120')")
    assert "severity=MAJOR" in asked[-1]
    assert "offset=0" in asked[-1]
    p.select_option("[data-testid=hf-state]", "cleared_unacknowledged")
    p.select_option("[data-testid=hf-kind]", "damping")
    for _ in range(50):
        if "kind=damping" in asked[-1]:
            break
        p.wait_for_timeout(100)
    assert "state=cleared_unacknowledged" in asked[-1]
    assert "kind=damping" in asked[-1]
    assert "severity=MAJOR" in asked[-1]


def _tab_to(page: Any, selector: str, limit: int = 80) -> int:
    """Press Tab until the focus is on an element matching ``selector``; return the count."""
    for n in range(1, limit + 1):
        page.keyboard.press("Tab")
        if page.evaluate("(s) => document.activeElement.matches(s)", selector):
            return n
    raise AssertionError(f"Tab never reached {selector}")


def test_operator_task_with_the_keyboard_alone(
    tab: Page, setup: PlantSetup, server: Server
) -> None:
    """Find the worst alarm, acknowledge it with a reason, open its trend: keys only."""
    p = tab.page
    sid = start_session(p, setup.model, setup.drift, "0")
    p.locator("[data-testid=alarm-active] li[data-isa=firing_unacknowledged]").first.wait_for(
        timeout=90_000
    )
    p.wait_for_selector("[data-testid=session-state]:text('finished')", timeout=90_000)
    p.evaluate("() => document.activeElement.blur()")
    # The worst alarm is the first of the active list: Tab reaches it from the page's start.
    _tab_to(p, "[data-testid=alarm-active] li[data-alarm]")
    first = p.evaluate("() => document.querySelector('[data-testid=alarm-active] li').dataset")
    assert p.evaluate("() => document.activeElement.dataset.alarm") == first["alarm"]
    assert first["isa"] == "firing_unacknowledged"
    alarm_id = first["alarm"]
    p.keyboard.press("Tab")  # to its Ack button
    assert p.evaluate("() => document.activeElement.dataset.testid") == "ack"
    p.keyboard.press("Enter")
    p.wait_for_selector("#alarm-dialog[open]")
    p.keyboard.type("kb operator")  # the name field has the focus the first time
    p.keyboard.press("Tab")
    p.keyboard.type("known warming of the IP: keyboard task")
    p.keyboard.press("Enter")  # OK is the form's default button
    p.wait_for_function("() => !document.querySelector('#alarm-dialog').open")
    # the focus is back on the alarm's row; Enter opens its mode's trend
    p.wait_for_function(
        "(id) => document.activeElement.dataset.alarm === id"
        " && document.activeElement.dataset.isa === 'firing_acknowledged'",
        arg=alarm_id,
    )
    p.keyboard.press("Enter")
    mode = server.http.get(f"/api/sessions/{sid}/alarms/{alarm_id}").json()["mode"]
    p.wait_for_function(
        "(mode) => document.querySelector('#trend-title').textContent.includes(`· mode ${mode} ·`)",
        arg=mode,
    )
    got = server.http.get(f"/api/sessions/{sid}/alarms/{alarm_id}").json()
    assert got["acknowledged"] is True
    assert got["acknowledged_by"] == "kb operator"
    assert got["ack_reason"] == "known warming of the IP: keyboard task"
    assert got["isa_state"] == "firing_acknowledged"
    # and it is shown: the row says who acknowledged it
    assert "acked by kb operator" in p.inner_text(f"li[data-alarm='{alarm_id}'] .note")

    # Shelve it for a free duration (95 min) after switching the finished replay to 100x:
    # counted on the wall clock, and the dialog and the pill say it outlasts the recording.
    r = server.http.post(f"/api/sessions/{sid}/control", json={"action": "speed", "speed": 100})
    assert r.status_code == 200, r.text
    p.wait_for_timeout(500)  # its status frame reaches the tab
    p.focus(f"li[data-alarm='{alarm_id}'] [data-testid=shelve]")
    p.keyboard.press("Enter")
    p.wait_for_selector("#alarm-dialog[open]")
    p.fill("[data-testid=shelve-amount]", "95")
    p.select_option("[data-testid=shelve-unit]", "60")
    assert "past the recording's end" in p.inner_text("[data-testid=shelve-until]")
    p.fill("[data-testid=alarm-reason]", "heater work")
    t0 = datetime.now(UTC)
    p.click("[data-testid=alarm-confirm]")
    note = p.locator(f"li[data-alarm='{alarm_id}'][data-isa=shelved] .note")
    note.wait_for()
    assert "past the replay's end" in note.inner_text()
    # its mode row no longer annunciates it but says it is shelved
    p.locator(
        f"[data-testid=mode-table] tr[data-model='{setup.model}'][data-mode='{mode}'] .isa-shelved"
    ).wait_for()
    got = server.http.get(f"/api/sessions/{sid}/alarms/{alarm_id}").json()
    until = datetime.fromisoformat(got["shelved_until_utc"])
    assert abs((until - t0).total_seconds() - 95 * 60) < 10
    assert got["shelved_until_replay_s"] is None
    assert got["shelve_reason"] == "heater work"
    assert got["shelved_by"] == "kb operator"
    p.set_viewport_size({"width": 1440, "height": 900})
    p.wait_for_timeout(300)
    p.screenshot(path=str(SHOTS / "real-alarm-shelved-1440x900.png"))
