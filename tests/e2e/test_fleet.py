"""The fleet page in a real chromium on a real server: two suspensions, their tiles, a tile
opening the right dashboard, a member whose data stopped, and axe-core on the page.

The server is this module's own (not the shared one of conftest.py): with two suspensions
``/`` is the fleet page, which the other modules' dashboard tests must not meet. Both
suspensions stream live through ``WS /ws/ingest/{suspension}``; WE goes on streaming in a
thread, WI stops after its first minute, so with ``?stale_after_s=4`` its tile turns stale.
"""

from __future__ import annotations

import json
import re
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from e2e_support import Page, Server, model_document, serve
from websockets.sync.client import connect

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "test-results" / "e2e"

AXE = ROOT / "tests" / "node" / "node_modules" / "axe-core" / "axe.min.js"
FS = 50.0
MIN_TEXT_PX = 13.0
STALE_AFTER_S = 4


class _Plant:
    """Samples of :func:`model_document`'s plant in innovation form, block after block."""

    def __init__(self, suspension: str, seed: int) -> None:
        doc = model_document(suspension=suspension)
        self.A, self.C, self.K = (np.array(doc[k]) for k in ("A", "C", "K"))
        self.S = np.array(doc["noise_covariance"])
        self.x = np.zeros(self.A.shape[0])
        self.rng = np.random.default_rng(seed)

    def block(self, n: int) -> dict[str, list[float]]:
        e = self.rng.multivariate_normal(np.zeros(3), self.S, size=n).T
        y = np.empty((3, n))
        for k in range(n):
            y[:, k] = self.C @ self.x + e[:, k]
            self.x = self.A @ self.x + self.K @ e[:, k]
        zeros = [0.0] * n
        names = ("xLvdt", "zLvdt", "tyLvdt")
        return {"xCorr": zeros} | {s: y[i].tolist() for i, s in enumerate(names)}


def _send(ws: Any, plant: _Plant, n: int) -> None:
    ws.send(json.dumps({"t0": time.time(), "sample_rate_hz": FS, "signals": plant.block(n)}))
    ack = json.loads(ws.recv())
    assert ack["ok"], ack


@pytest.fixture(scope="module")
def fleet_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    data_dir = tmp_path_factory.mktemp("modescope-fleet")
    env = {
        "MODESCOPE_TRACKING_WINDOW_S": "60",
        "MODESCOPE_TRACKING_STEP_S": "10",
        "MODESCOPE_REFERENCE_PERIOD_S": "0",
    }
    stop = threading.Event()
    feeder: threading.Thread | None = None
    with serve(data_dir, data_dir.parent / "uvicorn-fleet.log", env) as srv:
        try:
            feeder = _feed(srv, stop)
            yield srv
        finally:
            stop.set()
            if feeder is not None:
                feeder.join(timeout=10)


def _feed(srv: Server, stop: threading.Event) -> threading.Thread:
    """Models of both, a minute of data for each; then WE streams on (a thread), WI stops."""
    ws_base = srv.base_url.replace("http", "ws")
    plants = {}
    for i, name in enumerate(("WE", "WI")):
        doc = model_document(suspension=name, name=f"{name} e2e model")
        r = srv.http.post("/api/models", json=doc)
        assert r.status_code == 201, r.text
        plants[name] = _Plant(name, seed=10 + i)
        with connect(f"{ws_base}/ws/ingest/{name}") as ws:
            for _ in range(6):
                _send(ws, plants[name], 500)

    def run() -> None:
        with connect(f"{ws_base}/ws/ingest/WE") as ws:
            while not stop.wait(0.5):
                _send(ws, plants["WE"], 25)

    th = threading.Thread(target=run, name="fleet-feeder", daemon=True)
    th.start()
    return th


@pytest.fixture
def tab(fleet_server: Server, browser: Any, request: pytest.FixtureRequest) -> Iterator[Page]:
    out_dir = RESULTS / re.sub(r"[^\w.-]+", "_", request.node.name)
    out_dir.mkdir(parents=True, exist_ok=True)
    context = browser.new_context(viewport={"width": 1440, "height": 900})
    page = context.new_page()
    page.set_default_timeout(30_000)
    t = Page(page, out_dir)
    page.on("console", lambda m: t.errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: t.errors.append(f"uncaught: {e}"))
    try:
        yield t
    finally:
        context.close()


def _tile(p: Any, name: str) -> Any:
    return p.locator(f"[data-testid=fleet-tile][data-suspension={name}]")


def _fleet(p: Any, srv: Server) -> None:
    p.goto(f"{srv.base_url}/fleet.html?stale_after_s={STALE_AFTER_S}")
    p.wait_for_selector("body[data-ready='1']")
    _tile(p, "WI").wait_for()


def test_root_is_the_fleet_with_a_tile_per_suspension(tab: Page, fleet_server: Server) -> None:
    p = tab.page
    p.goto(fleet_server.base_url + "/")
    p.wait_for_url(re.compile(r"/fleet\.html$"))
    p.wait_for_selector("[data-testid=fleet-tile][data-suspension=WE]")
    names = p.locator("[data-testid=fleet-tile] .fleet-name").all_inner_texts()
    assert names == ["WE", "WI"]
    we = _tile(p, "WE")
    # live updates: the WE tile's modes get their tracking states from the streamed data
    p.wait_for_function(
        "() => /tracked|drifting|alarmed|warming up/.test(document.querySelector("
        "'[data-testid=fleet-tile][data-suspension=WE] [data-testid=fleet-modes]').textContent)"
    )
    assert we.locator("[data-testid=fleet-session]").inner_text().startswith("live live-WE")
    assert we.locator("[data-testid=fleet-models]").inner_text() == "WE e2e model"
    assert re.match(
        r"(none firing|\d+ (MAJOR|MINOR|INVALID))",
        we.locator("[data-testid=fleet-alarms]").inner_text(),
    )
    assert re.match(r"(ok|poor) \(NIS", we.locator("[data-testid=fleet-observer]").inner_text())
    assert re.match(r"\d+\.\d s$", we.locator("[data-testid=fleet-age]").inner_text())
    tab.screenshot("fleet-1440")
    assert tab.errors == []


def test_a_member_whose_data_stopped_says_so_in_words_and_colour(
    tab: Page, fleet_server: Server
) -> None:
    p = tab.page
    _fleet(p, fleet_server)
    wi, we = _tile(p, "WI"), _tile(p, "WE")
    p.wait_for_selector("[data-testid=fleet-tile][data-suspension=WI][data-status=stale]")
    assert wi.locator("[data-testid=fleet-status]").inner_text() == "STALE"
    assert (
        wi.locator("[data-testid=fleet-status-text]").inner_text().startswith("stale: no data for")
    )
    assert wi.locator("[data-testid=fleet-age]").inner_text().endswith(": stale")
    # the colour of stale (magenta, INVALID in EPICS' words), not WE's
    colours = p.evaluate(
        """() => [...document.querySelectorAll('[data-testid=fleet-tile]')].map((a) =>
            [a.dataset.suspension, getComputedStyle(a).borderLeftColor,
             getComputedStyle(a.querySelector('[data-testid=fleet-status]')).backgroundColor])"""
    )
    by = {name: (border, badge) for name, border, badge in colours}
    assert by["WI"] == ("rgb(255, 0, 255)", "rgb(255, 0, 255)")
    assert by["WE"][0] != "rgb(255, 0, 255)"
    assert we.get_attribute("data-status") != "stale"
    tab.screenshot("fleet-stale")


def test_a_tile_opens_its_suspensions_dashboard_by_enter_and_by_click(
    tab: Page, fleet_server: Server
) -> None:
    p = tab.page
    _fleet(p, fleet_server)
    # keyboard: Tab reaches the tiles in order; Enter on WI's opens WI's live session
    for _ in range(10):
        p.keyboard.press("Tab")
        if p.evaluate("() => document.activeElement.dataset.suspension") == "WI":
            break
    else:
        pytest.fail("Tab never reached the WI tile")
    p.keyboard.press("Enter")
    p.wait_for_url(re.compile(r"suspension=WI"))
    p.wait_for_selector("body[data-ready='1']")
    p.wait_for_function("() => window.modescope.sessionId() === 'live-WI'")
    assert p.inner_text("[data-testid=dashboard-suspension]") == "WI"
    # the joined session has no alarm: the list says so (it read "no session" before)
    active = p.locator("#alarm-active")
    active.filter(has_text="no active alarms").wait_for(timeout=15_000)
    assert "no session" not in active.inner_text()
    # and back to the fleet, then a click on WE's tile
    p.click("[data-testid=fleet-link]")
    p.wait_for_url(re.compile(r"/fleet\.html"))
    _tile(p, "WE").click()
    p.wait_for_url(re.compile(r"suspension=WE"))
    p.wait_for_selector("body[data-ready='1']")
    p.wait_for_function("() => window.modescope.sessionId() === 'live-WE'")
    p.wait_for_function("() => window.modescope.modeTime('" + _we_model(fleet_server) + ":0')")
    assert tab.errors == []


def _we_model(srv: Server) -> str:
    return next(m["id"] for m in srv.http.get("/api/models").json() if m["suspension"] == "WE")


def test_a_bad_suspension_in_the_address_is_said_not_crashed(
    tab: Page, fleet_server: Server
) -> None:
    p = tab.page
    p.goto(fleet_server.base_url + "/?suspension=..%2F..%2Fetc")
    p.wait_for_selector("body[data-ready='1']")
    p.wait_for_selector("#toast.show")
    assert "is not a suspension name" in p.inner_text("#toast")
    assert p.evaluate("() => window.modescope.sessionId()") is None


_SMALL_TEXT = """(min) => {
    const out = [];
    for (const e of document.querySelectorAll("body *")) {
        const own = [...e.childNodes].some((c) => c.nodeType === 3 && c.textContent.trim());
        if (!own || !e.getClientRects().length) continue;
        const px = parseFloat(getComputedStyle(e).fontSize);
        if (px < min) out.push(`${e.tagName} "${e.textContent.trim().slice(0, 20)}" ${px}px`);
    }
    return out;
}"""


def test_axe_finds_nothing_serious_on_the_fleet_page(tab: Page, fleet_server: Server) -> None:
    p = tab.page
    _fleet(p, fleet_server)
    p.wait_for_selector("[data-testid=fleet-tile][data-status=stale]")
    assert p.evaluate(_SMALL_TEXT, MIN_TEXT_PX) == []
    if not AXE.is_file():
        pytest.fail("tests/node/node_modules/axe-core is missing: run `make node-deps`")
    p.add_script_tag(path=str(AXE))
    result = p.evaluate("async () => await axe.run(document, { resultTypes: ['violations'] })")
    bad = [
        {"id": v["id"], "impact": v["impact"], "nodes": [n["target"] for n in v["nodes"]][:5]}
        for v in result["violations"]
        if v["impact"] in ("serious", "critical")
    ]
    assert bad == []
