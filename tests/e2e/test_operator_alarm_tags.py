"""An alarm's pending episodes and chattering latch, as the operator reads them (issue 15).

The server counts the pending blips of an alarm on its row (``episodes``) and latches a
chattering one firing (``chattering``; server/services/alarms/lifecycle.py). The display shows
each as a glyph and a word in the active list, in the history's state cell and in the alarm
dialog, and sorts a chattering alarm after the others of its ISA state and severity (a known
nuisance must not sit above the alarm that needs the operator now; panels/alarm_view.js).

Alarms are injected into the session's real websocket as frames built with the server's own
pydantic models (their ISA state is the server's computation); the history's page is answered
with the same models' JSON.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from typing import Any

import pytest
from e2e_support import (
    Page,
    PlantSetup,
    Server,
    axe_violations,
    close_tab,
    plant_setup,
    start_session,
)

from server import messages as m

pytestmark = [pytest.mark.e2e, pytest.mark.slow]


@pytest.fixture(scope="module")
def setup(server: Server, tmp_path_factory: pytest.TempPathFactory) -> Iterator[PlantSetup]:
    yield from plant_setup(server, tmp_path_factory.mktemp("tags-recordings"), "e2e tags")


@pytest.fixture
def tab(dashboard: Page) -> Iterator[Page]:
    yield dashboard
    close_tab(dashboard)


def _info(model: str, name: str, **over: Any) -> m.AlarmInfo:
    d: dict[str, Any] = {
        "id": name,
        "model": model,
        "mode": 0,
        "kind": "frequency",
        "state": "firing",
        "severity": "MAJOR",
        "since_s": 100.0,
        "fired_s": 100.0,
        "value": 0.54,
        "reference": 0.5,
    }
    return m.AlarmInfo(**{**d, **over})


def _alarms(model: str) -> list[m.AlarmInfo]:
    return [
        # the newest MAJOR, but chattering: after the MAJOR that fired once
        _info(model, "chat", since_s=400.0, chattering=True, episodes=5, mode=1),
        _info(model, "calm", since_s=300.0),
        _info(model, "minor", severity="MINOR", since_s=500.0),
        _info(model, "blips", state="pending", fired_s=None, since_s=450.0, episodes=3),
    ]


def _tags(page: Any, alarm: str, scope: str) -> list[dict[str, str]]:
    return list(
        page.locator(f"{scope} [data-alarm='{alarm}'] .tag").evaluate_all(
            """(els) => els.map((e) => ({tag: e.dataset.tag,
                glyph: e.querySelector('.glyph').textContent,
                word: e.textContent.slice(1).trim(), visible: e.getClientRects().length > 0}))"""
        )
    )


def test_episodes_and_chattering_show_in_the_list_the_history_and_the_dialog(
    tab: Page, setup: PlantSetup
) -> None:
    p = tab.page
    alarms = _alarms(setup.model)
    body = json.dumps([json.loads(a.model_dump_json()) for a in alarms])
    p.route(
        re.compile(r"/api/sessions/[^/]+/alarms\?.*order=newest"),
        lambda route: route.fulfill(
            status=200,
            headers={"Content-Type": "application/json", "X-Total-Count": str(len(alarms))},
            body=body,
        ),
    )
    sockets: list[Any] = []

    def relay(ws: Any) -> None:
        ws.connect_to_server()
        sockets.append(ws)

    p.route_web_socket(re.compile(r"/ws/sessions/"), relay)
    sid = start_session(p, setup.model, setup.steady, "1")
    p.locator(f"[data-testid=mode-table] tr[data-model='{setup.model}']").nth(1).wait_for()
    for a in alarms:
        sockets[-1].send(m.dump(m.AlarmMessage(t=a.since_s, session=sid, alarm=a)))
    p.wait_for_function(
        "() => document.querySelectorAll('[data-testid=alarm-active] li[data-alarm]').length === 4"
    )
    order = p.locator("[data-testid=alarm-active] li[data-alarm]").evaluate_all(
        "(els) => els.map((e) => e.dataset.alarm)"
    )
    assert order == ["calm", "chat", "minor", "blips"]

    # The active list: a glyph and a word each, visible; none on an alarm that fired once.
    active = "[data-testid=alarm-active]"
    want = [
        {"tag": "chattering", "glyph": "≋", "word": "chattering", "visible": True},
        {"tag": "episodes", "glyph": "↻", "word": "5 episodes", "visible": True},
    ]
    assert _tags(p, "chat", active) == want
    assert _tags(p, "blips", active) == [
        {"tag": "episodes", "glyph": "↻", "word": "3 episodes", "visible": True}
    ]
    assert _tags(p, "calm", active) == []
    label = p.get_attribute("li[data-alarm='chat']", "aria-label") or ""
    assert "chattering, 5 episodes" in label
    assert "latched" in (p.get_attribute("li[data-alarm='chat'] .tag.chatter", "title") or "")

    # The history: in the state cell, beside the ISA chip.
    history = "[data-testid=alarm-history]"
    p.locator(f"{history} tbody tr[data-alarm='chat']").wait_for()
    assert _tags(p, "chat", history) == want
    assert _tags(p, "calm", history) == []

    # the tags read for everyone (contrast, names), with the session still warming up
    assert axe_violations(p) == []

    # The dialog says both, with what they mean.
    p.click("li[data-alarm='chat'] [data-testid=ack]")
    p.wait_for_selector("#alarm-dialog[open]")
    what = p.inner_text("#alarm-dialog-what")
    assert "≋ chattering — it fired and cleared 3 times within 10 min" in what
    assert "↻ 5 episodes — how many times it went pending" in what
    tab.screenshot("episodes-chattering")
    assert axe_violations(p) == []
    p.keyboard.press("Escape")
    # an update in place keeps the row and changes its count
    again = alarms[0].model_copy(update={"episodes": 6})
    sockets[-1].send(m.dump(m.AlarmMessage(t=401.0, session=sid, alarm=again)))
    p.wait_for_function(
        "() => /6 episodes/.test(document.querySelector(\"li[data-alarm='chat'] .tags\")"
        ".textContent)"
    )
