"""Keyboard and reading: focus survives updates, rows act on Enter, shortcuts leave controls
alone, text is large enough at 1440 px and axe-core finds no serious or critical violation.

axe-core is the npm package of tests/node (``make node-deps``), injected into the page with
Playwright's ``add_script_tag`` (e2e_support.axe_violations). Updates are injected into the
session's real websocket with Playwright's ``route_web_socket``: frames built with the server's
pydantic models, sent to the page beside the server's own. The module's model and its sessions
are deleted after it (e2e_support.plant_setup): every e2e module shares the server.
"""

from __future__ import annotations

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

# WCAG 2.1 AA for this dashboard (issue 15): no text below 13 px at 1440 px wide.
MIN_TEXT_PX = 13.0


@pytest.fixture(scope="module")
def setup(server: Server, tmp_path_factory: pytest.TempPathFactory) -> Iterator[PlantSetup]:
    yield from plant_setup(server, tmp_path_factory.mktemp("kb-recordings"), "e2e kb")


@pytest.fixture
def tab(dashboard: Page) -> Iterator[Page]:
    yield dashboard
    close_tab(dashboard)


def _alarm_frame(sid: str, model: str, k: int, n: int) -> str:
    """The n-th update of injected alarm k: its value, severity and time change every time."""
    info = m.AlarmInfo(
        id=f"e2e-{k}",
        model=model,
        mode=k % 2,
        kind="frequency",
        state="firing",
        severity="MAJOR" if (n + k) % 2 else "MINOR",
        since_s=10.0 + n + k,
        fired_s=10.0 + n + k,
        value=0.5 + 0.001 * n,
        reference=0.5,
    )
    return m.dump(m.AlarmMessage(t=10.0 + n, session=sid, alarm=info))


def _renders(page: Any, panel: str) -> int:
    return int(page.evaluate("(p) => (window.modescope.stats()[p] || { n: 0 }).n", panel))


def test_focus_survives_100_updates_of_the_alarm_list(tab: Page, setup: PlantSetup) -> None:
    p = tab.page
    sockets: list[Any] = []

    def relay(ws: Any) -> None:
        ws.connect_to_server()  # the server's frames pass through unchanged
        sockets.append(ws)

    p.route_web_socket(re.compile(r"/ws/sessions/"), relay)
    sid = start_session(p, setup.model, setup.steady, "1")
    assert sockets
    for k in range(5):
        sockets[-1].send(_alarm_frame(sid, setup.model, k, 0))
    ack = p.locator("[data-testid=alarm-active] li[data-alarm='e2e-2'] [data-testid=ack]")
    ack.focus()
    p.evaluate("() => { window.__kept = document.activeElement; }")
    kept = "() => window.__kept === document.activeElement && window.__kept.isConnected"
    assert p.evaluate(kept)
    for n in range(1, 101):
        before = _renders(p, "alarms")
        sockets[-1].send(_alarm_frame(sid, setup.model, n % 5, n))
        p.wait_for_function("(n) => window.modescope.stats().alarms.n > n", arg=before)
        assert p.evaluate(kept), f"focus lost at update {n}"
    # The list was re-sorted under the focused row (severities and times changed) and the row
    # still says what it is about.
    assert p.evaluate("() => document.activeElement.closest('li').dataset.alarm") == "e2e-2"
    order = p.locator("[data-testid=alarm-active] li[data-alarm^='e2e-']").evaluate_all(
        "(els) => els.map((e) => e.dataset.alarm)"
    )
    assert sorted(order) == [f"e2e-{k}" for k in range(5)]
    # Enter on the focused button presses it: the dialog opens for that alarm.
    p.keyboard.press("Enter")
    p.wait_for_selector("#alarm-dialog[open]")
    assert "mode 0" in p.inner_text("#alarm-dialog-what")
    p.keyboard.press("Escape")


def test_rows_take_focus_and_act_on_enter(tab: Page, setup: PlantSetup) -> None:
    p = tab.page
    start_session(p, setup.model, setup.steady, "10")
    rows = p.locator(f"[data-testid=mode-table] tr[data-model='{setup.model}']")
    rows.nth(1).wait_for()
    # A mode row: Tab reaches it, Enter selects it (its trend).
    rows.nth(1).focus()
    p.keyboard.press("Enter")
    p.locator(
        f"[data-testid=mode-table] tr.selected[data-model='{setup.model}'][data-mode='1']"
    ).wait_for()
    assert p.evaluate("() => document.activeElement.dataset.mode") == "1"
    p.wait_for_function(
        "() => /· mode 1 ·/.test(document.querySelector('#trend-title').textContent)"
    )
    # A model row: Enter shows that model in the HSV and Fig. 6 panels.
    model_row = p.locator(f"[data-testid=model-list] tr[data-model='{setup.model}']")
    model_row.focus()
    p.keyboard.press("Enter")
    p.locator(f"[data-testid=model-list] tr.selected[data-model='{setup.model}']").wait_for()
    # Focusable: every row that acts on click is in the tab order.
    tabbable = p.evaluate(
        """() => [...document.querySelectorAll(
            "[data-testid=mode-table] tbody tr, [data-testid=model-list] tbody tr[data-model]")]
            .every((tr) => tr.tabIndex === 0)"""
    )
    assert tabbable


def test_space_on_a_focused_button_presses_it_and_does_not_pause(
    tab: Page, setup: PlantSetup, server: Server
) -> None:
    p = tab.page
    sid = start_session(p, setup.model, setup.steady, "10")
    p.wait_for_selector("[data-testid=session-state]:text('playing')")
    p.focus(".seg button[data-q=phase_deg]")
    p.keyboard.press("Space")
    p.locator(".seg button.on[data-q=phase_deg]").wait_for()
    p.wait_for_timeout(500)  # a control request would have landed by now
    assert server.http.get(f"/api/sessions/{sid}").json()["state"] == "playing"
    assert p.inner_text("[data-testid=session-state]").startswith("playing")
    # Away from any control the shortcut still pauses.
    p.evaluate("() => document.activeElement.blur()")
    p.locator("body").press("Space")
    p.wait_for_selector("[data-testid=session-state]:text('paused')")


_SMALL_TEXT = """(min) => {
    const out = [];
    for (const e of document.querySelectorAll("body *")) {
        const own = [...e.childNodes].some((c) => c.nodeType === 3 && c.textContent.trim());
        if (!own || !e.getClientRects().length) continue;
        const cs = getComputedStyle(e);
        if (cs.visibility === "hidden" || cs.display === "none") continue;
        const px = parseFloat(cs.fontSize);
        if (px < min) out.push(`${e.tagName.toLowerCase()}.${e.className.baseVal ?? e.className}`
            + ` "${e.textContent.trim().slice(0, 20)}" ${px}px`);
    }
    return out;
}"""


def test_the_dashboard_reads_at_1440_and_axe_finds_nothing_serious(
    tab: Page, setup: PlantSetup
) -> None:
    p = tab.page
    p.set_viewport_size({"width": 1440, "height": 900})
    start_session(p, setup.model, setup.drift, "0")
    # A firing alarm, mode rows, the Bode grid and Fig. 6: every kind of text on the page.
    p.locator("[data-testid=alarm-active] li[data-state=firing]").first.wait_for(timeout=90_000)
    p.wait_for_selector("[data-testid=session-state]:text('finished')", timeout=90_000)
    p.wait_for_function(
        "() => (document.querySelector('[data-testid=modal-plot]').data || []).length >= 2"
    )
    tab.screenshot("reading-1440")
    small = p.evaluate(_SMALL_TEXT, MIN_TEXT_PX)
    assert small == [], small
    assert axe_violations(p) == []
    # The page before any session, too.
    p.click("[data-testid=stop]")
    p.wait_for_selector("[data-testid=session-state]:text('no session')")
    assert axe_violations(p) == []
    assert p.evaluate(_SMALL_TEXT, MIN_TEXT_PX) == []
