"""The control-room wall (2560x1440, issue 15): at least 12 active alarm rows and every column of
the history, without scrolling the page, from a real session.

The alarms are the server's: two models of one six-mode plant watch a recording in which every
mode steps up by 8 % at 300 s, so the real tracker and alarm engine raise a frequency alarm per
mode and model (12). Nothing is injected into the page.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from e2e_support import (
    Page,
    Server,
    close_tab,
    model_document,
    remove_model,
    start_session,
    upload_recording,
    write_ambient_recording,
)

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

#: six well separated, lightly damped modes (50 Hz sampling): each its own alarm per model
WALL_FREQS_HZ = (0.3, 0.5, 0.8, 1.3, 2.0, 3.1)
WALL_DAMPING = (0.02,) * len(WALL_FREQS_HZ)
SHOTS = Path(tempfile.gettempdir()) / "modescope-alarm-shots"


@dataclass(frozen=True)
class Wall:
    models: list[str]
    drift: str


@pytest.fixture(scope="module")
def wall(server: Server, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Wall]:
    models = []
    for name in ("e2e wall A", "e2e wall B"):
        doc = model_document(WALL_FREQS_HZ, WALL_DAMPING, name=name)
        r = server.http.post("/api/models", json=doc)
        assert r.status_code == 201, r.text
        models.append(str(r.json()["id"]))
    rec = write_ambient_recording(
        tmp_path_factory.mktemp("wall") / "wall-drift-all-modes.mcap",
        freqs_hz=WALL_FREQS_HZ,
        damping=WALL_DAMPING,
        # The step comes after the reference: the engine calibrates each mode on its first
        # estimates (120 s windows from 120 s on), and a step at 150 s, inside those windows,
        # widened some modes' limits so that only 3 or 4 of the 6 fired. At 300 s all 6 fire,
        # with 600 s of drifted data for the CUSUM.
        duration_s=900.0,
        drift_from_s=300.0,
        drift_rel=0.08,
        drift_modes=tuple(range(len(WALL_FREQS_HZ))),
        seed=4,
    )
    yield Wall(models, upload_recording(server, rec))
    for m in models:
        remove_model(server, m)  # the e2e server is shared: leave it without them


@pytest.fixture
def tab(dashboard: Page) -> Iterator[Page]:
    yield dashboard
    close_tab(dashboard)


# What fits: alarm rows inside both the list's box and the window, history headers and cells
# inside the history's box and the window, no Ack/Shelve button cut, and the page's height.
_FIT = """() => {
    const inside = (e, box) => {
        const r = e.getBoundingClientRect();
        return r.height > 0 && r.top >= box.top - 1 && r.bottom <= box.bottom + 1
            && r.left >= box.left - 1 && r.right <= box.right + 1;
    };
    const view = {top: 0, left: 0, bottom: innerHeight, right: innerWidth};
    const list = document.querySelector('[data-testid=alarm-active]');
    const lb = list.getBoundingClientRect();
    const rows = [...list.querySelectorAll('li[data-alarm]')]
        .filter((li) => inside(li, lb) && inside(li, view)).length;
    const hist = document.querySelector('#alarm-history-box').getBoundingClientRect();
    const heads = [...document.querySelectorAll('#alarm-history thead th')]
        .filter((th) => getComputedStyle(th).display !== 'none');
    const cut = heads.filter((th) => !inside(th, hist) || !inside(th, view))
        .map((th) => th.textContent);
    const cells = [...document.querySelectorAll('#alarm-history tbody tr:first-child td')]
        .filter((td) => getComputedStyle(td).display !== 'none')
        .filter((td) => !inside(td, hist)).length;
    const buttons = [...list.querySelectorAll('li[data-alarm] button')]
        .filter((b) => inside(b, lb)).filter((b) => !inside(b, view)).length;
    return {scroll: document.scrollingElement.scrollHeight, inner: innerHeight, rows,
            cut, cells, buttons, heads: heads.map((th) => th.textContent)};
}"""


def test_wall_shows_12_real_active_alarms_and_every_history_column_without_scrolling(
    tab: Page, wall: Wall, server: Server
) -> None:
    p = tab.page
    p.set_viewport_size({"width": 2560, "height": 1440})
    sid = start_session(p, wall.models, wall.drift, "0")
    p.wait_for_selector("[data-testid=session-state]:text('finished')", timeout=240_000)
    # the server's own alarms: at least 12 active, of both models and of several modes
    active = [
        a
        for a in server.http.get(f"/api/sessions/{sid}/alarms", params={"limit": 1000}).json()
        if a["isa_state"] != "normal"
    ]
    assert len(active) >= 12, [(a["model"], a["mode"], a["kind"]) for a in active]
    assert {a["model"] for a in active} == set(wall.models)
    assert len({(a["model"], a["mode"]) for a in active}) >= 10
    p.wait_for_function(
        "(n) => document.querySelectorAll('[data-testid=alarm-active] li[data-alarm]')"
        ".length === n",
        arg=len(active),
    )
    shown = p.locator("[data-testid=alarm-active] li[data-alarm]").evaluate_all(
        "(els) => els.map((e) => e.dataset.alarm)"
    )
    assert set(shown) == {a["id"] for a in active}
    # two models raise the same mode's alarm: each row starts with its model's name
    names = {m["id"]: m["name"] for m in server.http.get("/api/models").json()}
    whats = p.locator("[data-testid=alarm-active] li[data-alarm]").evaluate_all(
        "(els) => els.map((e) => [e.dataset.model, e.querySelector('.what').textContent])"
    )
    assert all(what.startswith(f"{names[m]} · mode ") for m, what in whats), whats
    # the history is the server's too, every alarm on its first page
    p.wait_for_function(
        "() => /^1–\\d+ of \\d+$/.test(document.querySelector('[data-testid=history-count]')"
        ".textContent)"
    )
    assert p.locator("[data-testid=alarm-history] tbody tr").count() >= 12
    p.wait_for_timeout(500)  # plots settle
    fit: dict[str, Any] = p.evaluate(_FIT)
    SHOTS.mkdir(exist_ok=True)
    p.screenshot(path=str(SHOTS / "wall-2560x1440.png"))
    tab.screenshot("wall-real-alarms")
    assert fit["scroll"] <= fit["inner"], fit
    assert fit["rows"] >= 12, fit
    # two models: the history's model column shows, with ref and ack, each whole
    assert {"model", "ref", "ack"} <= set(fit["heads"]), fit
    assert fit["cut"] == [], fit
    assert fit["cells"] == 0, fit
    assert fit["buttons"] == 0, fit
    assert [e for e in tab.errors if "Failed to load resource" not in e] == []
