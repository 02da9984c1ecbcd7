"""Shared sessions made explicit (issue 15): the bar says whose session its controls act
on; a joined session's speed, position, pause and restart are changed only after the
operator confirms (it changes for everyone); Stop ends one's own session and Leave only
leaves a joined one; Restart goes back to zero; a session being started shows its progress.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from e2e_support import Page, Server, model_document, upload_recording, write_ambient_recording

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

FREQS_HZ = (0.5, 1.3)
DAMPING = (0.02, 0.03)

#: Every text the progress pill shows from now on (it may come and go between two polls).
_WATCH_PROGRESS = """() => {
    window.__progress = [];
    const pill = document.querySelector("[data-testid=session-progress]");
    new MutationObserver(() => { if (!pill.hidden) window.__progress.push(pill.textContent); })
        .observe(pill, { childList: true, characterData: true, subtree: true, attributes: true });
}"""


@pytest.fixture(scope="module")
def setup(server: Server, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, str]:
    r = server.http.post("/api/models", json=model_document(name="e2e shared model"))
    assert r.status_code == 201, r.text
    path = write_ambient_recording(
        tmp_path_factory.mktemp("shared") / "shared.mcap",
        freqs_hz=FREQS_HZ,
        damping=DAMPING,
        duration_s=600.0,
    )
    return str(r.json()["id"]), upload_recording(server, path)


@pytest.fixture
def tab(dashboard: Page, server: Server) -> Iterator[Page]:
    yield dashboard
    for s in server.http.get("/api/sessions").json():  # free the two cores
        server.http.delete(f"/api/sessions/{s['id']}")


def _state(server: Server, sid: str) -> dict[str, Any]:
    r = server.http.get(f"/api/sessions/{sid}")
    assert r.status_code == 200, r.text
    body: dict[str, Any] = r.json()
    return body


def _position(page: Any) -> float:
    return float(page.evaluate("document.querySelector('[data-testid=clock]').dataset.position"))


def test_ones_own_session_starts_with_progress_restarts_and_stops(
    tab: Page, server: Server, setup: tuple[str, str]
) -> None:
    model, rec = setup
    page = tab.page
    page.wait_for_selector(f"[data-testid=source-select] option[value='{rec}']", state="attached")
    page.select_option("[data-testid=source-select]", rec)
    page.select_option("[data-testid=speed-select]", "10")
    for box in page.locator("[data-testid=model-list] tr[data-model] input[type=checkbox]").all():
        box.set_checked(box.locator("xpath=ancestor::tr").get_attribute("data-model") == model)
    page.evaluate(_WATCH_PROGRESS)
    page.click("[data-testid=start]")
    page.wait_for_selector("[data-testid=connection]:text('connected')")
    sid = page.evaluate("() => window.modescope.sessionId()")
    # The start showed its progress: what was asked while the request was out, then the
    # server's own start-up phase (the warm-up of the tracking windows, with its share)
    # while the rows had no estimate yet; it went when the server said the session runs.
    page.wait_for_selector("[data-testid=mode-table] tbody tr")
    page.wait_for_selector("[data-testid=session-progress]", state="hidden", timeout=60_000)
    seen = page.evaluate("window.__progress")
    assert any(t.startswith("starting: opening shared.mcap and 1 model") for t in seen), seen
    warm = [t for t in seen if t.startswith("started: warming up: ")]
    assert warm, seen
    assert re.search(r"of the 120 s of data the tracking windows need .* · \d+ %$", warm[0])
    assert _state(server, sid)["startup"]["phase"] == "running"
    assert page.inner_text("[data-testid=session-owner]") == "your replay"
    assert page.inner_text("[data-testid=stop]") == "Stop"
    # Restart: from zero, at once (it is one's own), playing.
    page.wait_for_function(
        "() => Number(document.querySelector('[data-testid=clock]').dataset.position) > 60"
    )
    before = _state(server, sid)["position_s"]
    page.click("[data-testid=restart]")
    page.wait_for_function(
        "(p) => Number(document.querySelector('[data-testid=clock]').dataset.position) < p",
        arg=before - 30,
    )
    st = _state(server, sid)
    assert st["state"] == "playing"
    assert st["position_s"] < before - 30
    assert not page.locator("[data-testid=shared-dialog]").is_visible()
    tab.screenshot("own")
    # Stop ends it on the server.
    page.click("[data-testid=stop]")
    page.wait_for_selector("[data-testid=session-state]:text('no session')")
    assert server.http.get(f"/api/sessions/{sid}").status_code == 404
    assert page.inner_text("[data-testid=session-owner]") == "no session"
    assert [e for e in tab.errors if "Failed to load resource" not in e] == []


def test_a_joined_session_changes_only_after_asking_and_leave_leaves_it_running(
    tab: Page, server: Server, setup: tuple[str, str]
) -> None:
    model, rec = setup
    body = {"recording": rec, "models": [model], "speed": 10, "loop": True}
    r = server.http.post("/api/sessions", json=body)
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    page = tab.page
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    page.wait_for_selector(
        f"[data-testid=source-select] option[value='live:{sid}']", state="attached"
    )
    page.select_option("[data-testid=source-select]", f"live:{sid}")
    page.click("[data-testid=start]")
    page.wait_for_selector("[data-testid=connection]:text('connected')")
    owner = page.inner_text("[data-testid=session-owner]")
    assert owner.startswith("shared"), owner
    assert page.inner_text("[data-testid=stop]") == "Leave"
    page.wait_for_function(
        "() => Number(document.querySelector('[data-testid=clock]').dataset.position) > 30"
    )
    dialog = page.locator("[data-testid=shared-dialog]")
    # A speed chosen in the box asks first; cancelled, nothing changes, the box goes back.
    page.select_option("[data-testid=speed-select]", "1")
    dialog.wait_for()
    assert "everyone" in dialog.inner_text()
    page.click("[data-testid=shared-cancel]")
    dialog.wait_for(state="hidden")
    assert _state(server, sid)["speed"] == 10
    assert page.input_value("[data-testid=speed-select]") == "10"
    # Confirmed, it changes for everyone (to real time: no loop wraps while we look).
    page.select_option("[data-testid=speed-select]", "1")
    page.click("[data-testid=shared-confirm]")
    t0 = time.monotonic()
    while _state(server, sid)["speed"] != 1:
        assert time.monotonic() - t0 < 10, "the speed never changed"
        time.sleep(0.1)
    # Pause asks too (cancelled: still playing); Restart asks, then goes back to zero.
    page.click("[data-testid=play]")
    dialog.wait_for()
    page.click("[data-testid=shared-cancel]")
    dialog.wait_for(state="hidden")
    assert _state(server, sid)["state"] == "playing"
    before = _state(server, sid)["position_s"]
    assert before > 30
    page.click("[data-testid=restart]")
    dialog.wait_for()
    tab.screenshot("asks-first")
    page.click("[data-testid=shared-confirm]")
    page.wait_for_function(
        "() => Number(document.querySelector('[data-testid=clock]').dataset.position) < 10"
    )
    st = _state(server, sid)
    assert st["state"] == "playing"
    assert st["position_s"] < 10
    # Leave: the tab leaves, the session runs on for the others, the source box is fresh.
    page.click("[data-testid=stop]")
    page.wait_for_selector("[data-testid=session-state]:text('no session')")
    assert _state(server, sid)["state"] == "playing"
    option = page.locator(f"[data-testid=source-select] option[value='live:{sid}']")
    assert "1×" in option.inner_text()
    assert "10×" not in option.inner_text()  # the speed it had when the tab joined
    assert page.input_value("[data-testid=speed-select]") == "100"  # one's own next speed
    assert [e for e in tab.errors if "Failed to load resource" not in e] == []


def test_keys_on_a_joined_session_ask_too(
    tab: Page, server: Server, setup: tuple[str, str], tmp_path: Path
) -> None:
    model, rec = setup
    body = {"recording": rec, "models": [model], "speed": 10, "loop": True}
    sid = server.http.post("/api/sessions", json=body).json()["id"]
    page = tab.page
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    page.wait_for_selector(
        f"[data-testid=source-select] option[value='live:{sid}']", state="attached"
    )
    page.select_option("[data-testid=source-select]", f"live:{sid}")
    page.click("[data-testid=start]")
    page.wait_for_selector("[data-testid=connection]:text('connected')")
    page.evaluate("document.activeElement.blur()")
    page.keyboard.press("Space")  # the shortcut: pause, on a shared session, asks first
    dialog = page.locator("[data-testid=shared-dialog]")
    dialog.wait_for()
    page.keyboard.press("Escape")
    dialog.wait_for(state="hidden")
    assert _state(server, sid)["state"] == "playing"
