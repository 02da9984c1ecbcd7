"""A replay in the browser: trends grow, pause holds them, seek moves the clock, a drift alarms."""

from __future__ import annotations

import json
import re
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from e2e_support import (
    DAMPING,
    FREQS_HZ,
    Page,
    PlantSetup,
    Server,
    close_tab,
    model_document,
    plant_setup,
    remove_model,
    start_session,
    upload_recording,
    write_ambient_recording,
)
from websockets.sync.client import connect

# A replay takes a few seconds of wall time per test.
pytestmark = [pytest.mark.e2e, pytest.mark.slow]


@dataclass(frozen=True)
class Setup(PlantSetup):
    excited: str  # an open-loop experiment: white noise on xCorr


@pytest.fixture(scope="module")
def setup(server: Server, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Setup]:
    d = tmp_path_factory.mktemp("recordings")
    # steady for 1200 s: at 100x a joining tab still finds it running
    for plant in plant_setup(server, d, "e2e session model", steady_s=1200.0):
        excited = write_ambient_recording(
            d / "excited.mcap",
            freqs_hz=FREQS_HZ,
            damping=DAMPING,
            duration_s=400.0,
            excitation_rms=1.0,
            seed=3,
        )
        yield Setup(plant.model, plant.steady, plant.drift, upload_recording(server, excited))


def _points(page: Page) -> int:
    return int(page.page.get_attribute("[data-testid=trend-plot]", "data-points") or 0)


def _settled_points(page: Page, quiet_s: float = 1.5, timeout_s: float = 20.0) -> int:
    """The trend's point count once it has not changed for ``quiet_s``."""
    last, since = _points(page), time.monotonic()
    while time.monotonic() - since < quiet_s:
        assert time.monotonic() - since < timeout_s, "the trend never settled"
        time.sleep(0.1)
        now = _points(page)
        if now != last:
            last, since = now, time.monotonic()
    return last


def _position(page: Page) -> float:
    return float(page.page.get_attribute("[data-testid=clock]", "data-position") or "nan")


def _selected_mode_view(page: Page) -> dict[str, Any]:
    """What the table row of the selected mode, its trend and Fig. 6 show, read at once."""
    return dict(
        page.page.evaluate(
            """() => {
        const row = document.querySelector("[data-testid=mode-table] tr.selected");
        const cells = [...row.querySelectorAll("td")].map((td) => td.textContent);
        const plot = document.querySelector("[data-testid=trend-plot]");
        const last = (tr) => {
            for (let i = tr.y.length - 1; i >= 0; i--) {
                if (tr.y[i] !== null) return [tr.x[i], tr.y[i]];
            }
            return [null, null];
        };
        const [tf, f] = last(plot.data[1]);
        const [, z] = last(plot.data[2]);
        const fmt = (x, d) => (x === null ? "–" : Number(x).toPrecision(d));
        const modal = document.querySelector("[data-testid=modal-plot]");
        return {
            mode: Number(row.dataset.mode),
            row_f: cells[3], row_zeta: cells[6], row_t: Number(row.dataset.t),
            trend_title: document.querySelector("#trend-title").textContent,
            trend_f: fmt(f, 4), trend_zeta: fmt(z, 3), trend_t: tf,
            modal_title: document.querySelector("#modal-title").textContent,
            modal_traces: (modal.data || []).filter((tr) => (tr.xaxis || "x") === "x").length,
        };
    }"""
        )
    )


@pytest.fixture
def tab(dashboard: Page) -> Iterator[Page]:
    yield dashboard
    close_tab(dashboard)  # free the two cores: stop whatever session the test started


def test_trends_grow_pause_holds_and_seek_moves_the_clock(
    tab: Page, setup: Setup, server: Server
) -> None:
    p = tab.page
    sid = start_session(tab.page, setup.model, setup.steady, "10")
    # One row per mode of the model, with the model's reference frequency.
    rows = p.locator(f"[data-testid=mode-table] tr[data-model='{setup.model}']")
    rows.nth(len(FREQS_HZ) - 1).wait_for()
    assert rows.count() == len(FREQS_HZ)
    # At 10x the first 120 s tracking window takes 12 s to fill: meanwhile every row says it
    # is warming up (with the wall seconds left at this speed: the server's figure is
    # session time), none is greyed as untracked.
    warming = p.locator(
        f"[data-testid=mode-table] tr[data-model='{setup.model}'] [data-testid=warming]"
    )
    warming.first.wait_for()
    left = re.fullmatch(r"warming up \((\d+) s left at 10×\)", warming.first.inner_text())
    assert left, warming.first.inner_text()
    assert int(left.group(1)) <= 12  # 120 s of data at 10x
    assert rows.first.get_attribute("data-tracking-state") == "warming_up"
    assert p.locator("[data-testid=mode-table] tr.untracked").count() == 0
    assert "modes warming up" in p.inner_text("#models-in-session")
    tab.screenshot("warming-up")
    p.wait_for_function(
        "() => Number(document.querySelector('[data-testid=trend-plot]').dataset.points) >= 3"
    )
    first = _points(tab)
    p.wait_for_function(
        "(n) => Number(document.querySelector('[data-testid=trend-plot]').dataset.points) > n",
        arg=first + 2,
    )
    grown = _points(tab)
    assert grown > first
    # What the figure shows is what the counter says (Plotly's own data).
    drawn = p.evaluate("() => document.querySelector('[data-testid=trend-plot]').data[0].x.length")
    assert drawn >= grown - 1
    tab.screenshot("playing")

    # Fig. 6: one trace per mode from xCorr, each peaking at its mode's frequency.
    p.wait_for_function(
        "() => (document.querySelector('[data-testid=modal-plot]').data || []).length >= 2"
    )
    peaks = p.evaluate(
        """() => document.querySelector("[data-testid=modal-plot]").data
            .filter((tr) => (tr.xaxis || "x") === "x")
            .map((tr) => tr.x[tr.y.indexOf(Math.max(...tr.y))])"""
    )
    assert sorted(peaks) == pytest.approx(list(FREQS_HZ), rel=0.05)

    # Pause (space bar, away from any control: Start still has the focus and would take the
    # key): the trend and the clock stop.
    p.evaluate("() => document.activeElement.blur()")
    p.locator("body").press("Space")
    p.wait_for_selector("[data-testid=session-state]:text('paused')")
    # Frames in flight land and the throttled trend draws them (up to 8x its drawing cost
    # apart on a loaded machine), then nothing moves.
    held_points, held_pos = _settled_points(tab), _position(tab)
    time.sleep(2.0)
    assert _points(tab) == held_points
    assert _position(tab) == held_pos
    assert server.http.get(f"/api/sessions/{sid}").json()["state"] == "paused"

    # Seek forward with the arrow key: the clock moves by the step and the server agrees.
    p.locator("body").press("ArrowRight")
    p.wait_for_function(
        "(x) => Number(document.querySelector('[data-testid=clock]').dataset.position) >= x",
        arg=held_pos + 59.0,
    )
    # The server applies the seek when the control request lands; poll it briefly.
    deadline = time.monotonic() + 10
    while True:
        server_pos = server.http.get(f"/api/sessions/{sid}").json()["position_s"]
        if abs(server_pos - (held_pos + 60.0)) <= 1.0 or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    assert server_pos == pytest.approx(held_pos + 60.0, abs=1.0)
    # ...and the dashboard's clock shows the server's position, still paused.
    p.wait_for_function(
        "(x) => Math.abs(Number(document.querySelector('[data-testid=clock]').dataset.position)"
        " - x) <= 1",
        arg=server_pos,
    )
    assert p.inner_text("[data-testid=session-state]").startswith("paused")
    tab.screenshot("paused-after-seek")
    assert [e for e in tab.errors if "Failed to load resource" not in e] == []


def test_drift_fires_an_alarm_that_can_be_acknowledged(
    tab: Page, setup: Setup, server: Server
) -> None:
    p = tab.page
    assert not p.is_checked("#cue-toggle")  # the cue is off by default
    p.check("#cue-toggle")
    sid = start_session(tab.page, setup.model, setup.drift, "0")  # as fast as possible
    firing = p.locator(
        f"[data-testid=alarm-active] li[data-state=firing][data-model='{setup.model}']"
    )
    firing.first.wait_for(timeout=90_000)
    li = firing.first
    alarm_id = li.get_attribute("data-alarm")
    severity = li.get_attribute("data-severity")
    assert severity in ("MINOR", "MAJOR")
    # The title-bar cue names the worst unacknowledged firing severity.
    p.wait_for_function("(sev) => document.title.includes(sev)", arg=severity)
    # The mode row carries the alarm's colour and severity too (the table redraws at 4 Hz);
    # by then the alarm may have escalated from MINOR to MAJOR.
    p.locator(
        "[data-testid=mode-table] tr[data-severity=MINOR], "
        "[data-testid=mode-table] tr[data-severity=MAJOR]"
    ).first.wait_for()
    # At this very moment (one read of the page, no waiting) the trend of the selected mode
    # ends on the tracked values its table row shows, and Fig. 6 shows the session's model.
    seen = _selected_mode_view(tab)
    assert seen["trend_title"].startswith(f"e2e session model · mode {seen['mode']} ·")
    assert seen["trend_f"] == seen["row_f"] != "–"
    assert seen["trend_zeta"] == seen["row_zeta"] != "–"
    assert seen["trend_t"] == pytest.approx(seen["row_t"])
    assert seen["modal_title"].startswith("e2e session model ·"), seen["modal_title"]
    assert seen["modal_traces"] == len(FREQS_HZ)
    tab.screenshot("firing")

    li.locator("[data-testid=ack]").click()
    p.fill("[data-testid=alarm-author]", "e2e operator")
    p.fill("[data-testid=alarm-reason]", "e2e: known temperature drift")
    p.click("[data-testid=alarm-confirm]")
    p.locator(f"[data-testid=alarm-active] li[data-alarm='{alarm_id}'].acked").wait_for()
    alarms = server.http.get(f"/api/sessions/{sid}/alarms").json()
    mine = [a for a in alarms if a["id"] == alarm_id]
    assert mine
    assert mine[0]["acknowledged"] is True
    # The cue follows acknowledgement: it counts only firing alarms nobody acknowledged.
    p.wait_for_function(
        """() => {
            const n = document.querySelectorAll(
                "[data-testid=alarm-active] li[data-state=firing]:not(.acked)").length;
            return n === 0 ? document.title === "modescope" : document.title.includes(`(${n})`);
        }"""
    )
    tab.screenshot("acknowledged")

    # Shelve it with a reason: the server records the reason and the end of the shelving.
    li = p.locator(f"[data-testid=alarm-active] li[data-alarm='{alarm_id}']")
    li.locator("[data-testid=shelve]").click()
    p.click("[data-testid=alarm-confirm]")  # without a reason: refused in the dialog
    assert "reason" in p.inner_text("#alarm-dialog-error")
    p.fill("[data-testid=alarm-reason]", "e2e: IP heater work until noon")
    p.click("[data-testid=alarm-confirm]")
    li.locator(".pill:text-matches('shelved until')").wait_for()
    shelved = [
        a for a in server.http.get(f"/api/sessions/{sid}/alarms").json() if a["id"] == alarm_id
    ]
    assert shelved[0]["shelve_reason"] == "e2e: IP heater work until noon"
    assert shelved[0]["isa_state"] == "shelved"
    tab.screenshot("shelved")

    # The server's 1 s trend bins of the same mode end on the tracked value the table shows.
    p.select_option("[data-testid=trend-view]", "history-1s")
    p.wait_for_function(
        "() => document.querySelector('#trend-title').textContent.endsWith('1 s bins')"
        " && Number(document.querySelector('[data-testid=trend-plot]').dataset.points) > 0"
    )
    hist = p.evaluate(
        """() => {
        const plot = document.querySelector("[data-testid=trend-plot]");
        const f = plot.data[1].y.filter((v) => v !== null);
        const row = document.querySelector("[data-testid=mode-table] tr.selected");
        const rowF = row.querySelectorAll("td")[3].textContent;
        return { f, gaps: plot.data[1].connectgaps === true, row_f: rowF };
    }"""
    )
    assert len(hist["f"]) >= 10  # one tracked value every 10 s from 120 s to 900 s
    assert hist["gaps"]  # bins without a tracked value do not break the line
    assert hist["f"][-1] == pytest.approx(float(hist["row_f"]), rel=0.01)
    tab.screenshot("history")
    assert json.dumps(tab.errors).count("uncaught") == 0


def test_bode_matrix_draws_the_measured_dots_beside_the_model_lines(
    tab: Page, setup: Setup
) -> None:
    p = tab.page
    # Before the session: the model's own lines only (its row in the list is clicked).
    p.click(f"[data-testid=model-list] tr[data-model='{setup.model}'] td.name")
    p.wait_for_function(
        """() => {
            const g = document.querySelector("[data-testid=bode-plot]");
            return g && g.data && g.data.some((t) => t.name === "model xCorr→xLvdt");
        }"""
    )
    assert (
        p.evaluate(
            "() => document.querySelector('[data-testid=bode-plot]').data"
            ".filter((t) => t.mode === 'markers').length"
        )
        == 0
    )
    start_session(tab.page, setup.model, setup.excited, "0")
    # The session's Welch H1 estimate arrives after a minute of data: dots beside the lines.
    p.wait_for_function(
        "() => Number(document.querySelector('[data-testid=bode-plot]').dataset.measured) > 0",
        timeout=60_000,
    )
    cell = p.evaluate(
        """() => {
        const d = document.querySelector("[data-testid=bode-plot]").data;
        const pick = (name) => d.find((t) => t.name === name);
        const m = pick("model xCorr→xLvdt");
        const h = pick("measured xCorr→xLvdt");
        return { line: [m.x, m.y, m.mode], dots: [h.x, h.y, h.mode],
                 title: document.querySelector("[data-testid=bode-title]").textContent };
    }"""
    )
    assert cell["line"][2] == "lines"
    assert cell["dots"][2] == "markers"
    assert "dots: measured" in cell["title"]
    # The recording is the model's own plant under white noise: around the two resonances,
    # where the excitation dominates the noise, the dots lie on the line.
    fx, fy = (np.asarray(v, dtype=float) for v in cell["line"][:2])
    fy, fx = fy[fx > 0], fx[fx > 0]  # a Welch grid starts at 0 Hz
    dx, dy = (np.asarray(v, dtype=float) for v in cell["dots"][:2])
    near = np.zeros(dx.shape, dtype=bool)
    for f0 in FREQS_HZ:
        near |= np.abs(dx / f0 - 1) < 0.15
    assert near.sum() >= 5
    model_at = 10 ** np.interp(np.log10(dx[near]), np.log10(fx), np.log10(fy))
    ratio = dy[near] / model_at
    assert np.median(np.abs(np.log10(ratio))) < 0.15, ratio
    tab.screenshot("measured")
    assert [e for e in tab.errors if "Failed to load resource" not in e] == []


def test_a_tab_joining_a_running_replay_starts_its_trend_from_the_server_history(
    tab: Page, setup: Setup, server: Server
) -> None:
    p = tab.page
    # 1200 s in 12 s: still running at the join
    sid = start_session(tab.page, setup.model, setup.steady, "100")
    p.wait_for_function(
        "() => Number(document.querySelector('[data-testid=clock]').dataset.position) > 120"
    )
    # A second tab (an operator's other screen) joins the replay from its source box.
    other = p.context.new_page()
    errors: list[str] = []
    other.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    other.goto(server.base_url + "/")
    other.wait_for_selector("body[data-ready='1']")
    other.wait_for_selector(
        f"[data-testid=source-select] option[value='live:{sid}']", state="attached"
    )
    other.select_option("[data-testid=source-select]", f"live:{sid}")
    other.click("[data-testid=start]")
    other.wait_for_selector("[data-testid=connection]:text('connected')")
    joined_at = float(
        other.wait_for_function(
            "() => Number(document.querySelector('[data-testid=clock]').dataset.position) || null"
        ).json_value()
    )
    # Its trend reaches back before it joined: the server's 1 s bins of the selected mode.
    first = other.wait_for_function(
        """(t) => {
            const g = document.querySelector("[data-testid=trend-plot]");
            const x = g && g.data && g.data[0] ? g.data[0].x : [];
            return x.length && x[0] < t - 30 ? x[0] : null;
        }""",
        arg=joined_at,
    ).json_value()
    assert first < joined_at - 30
    other.screenshot(path=str(tab.out_dir / "joined.png"), full_page=True)
    other.close()
    assert [e for e in errors if "Failed to load resource" not in e] == []


def test_modes_the_server_does_not_track_are_greyed_with_its_reason(
    tab: Page, setup: Setup, server: Server
) -> None:
    # The plant's two resonances and a third mode the recording does not hold: the tracker
    # finds no pole for it, the server says so (tracked false, with its reason).
    doc = model_document((*FREQS_HZ, 3.0), (*DAMPING, 0.02), name="e2e model with a ghost mode")
    r = server.http.post("/api/models", json=doc)
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    p = tab.page
    p.reload()
    p.wait_for_selector("body[data-ready='1']")
    sid = start_session(p, mid, setup.steady, "0")
    p.wait_for_selector("[data-testid=session-state]:text('finished')", timeout=60_000)
    # What the server says (the latest modes frame, sent first to a new client) is what the
    # rows show, once the table has drawn its last frame.
    with connect(server.base_url.replace("http", "ws", 1) + f"/ws/sessions/{sid}") as ws:
        for _ in range(100):
            frame = json.loads(ws.recv(timeout=10))
            if frame["type"] == "modes" and frame["model"] == mid:
                break
    want = {m["index"]: m for m in frame["modes"]}
    # the reason's words change from window to window ("in only 1 of 37 windows"): wait for
    # the row to show the last frame's, not only its tracked flag
    p.wait_for_function(
        """(want) => want.every(([k, tracked, why]) => {
            const tr = document.querySelector(`[data-testid=mode-table] tr[data-mode='${k}']`);
            return tr && tr.dataset.tracked === String(tracked)
                && (tracked || tr.title === `not tracked: ${why}`);
        })""",
        arg=[[k, m["tracked"], m.get("untracked_reason")] for k, m in want.items()],
    )
    seen = p.evaluate(
        """() => [...document.querySelectorAll("[data-testid=mode-table] tbody tr")].map((tr) => ({
            mode: Number(tr.dataset.mode), tracked: tr.dataset.tracked,
            grey: tr.classList.contains("untracked"), title: tr.title,
            badge: tr.querySelector(".sev").textContent }))"""
    )
    by_mode = {row["mode"]: row for row in seen}
    for k in (0, 1, 2):
        assert by_mode[k]["tracked"] == str(want[k]["tracked"]).lower(), (k, by_mode, want)
        assert by_mode[k]["grey"] is (not want[k]["tracked"])
    assert want[2]["tracked"] is False
    assert by_mode[2]["title"] == f"not tracked: {want[2]['untracked_reason']}"
    assert by_mode[2]["badge"] == "untracked"
    assert {by_mode[0]["badge"], by_mode[1]["badge"]} <= {"OK", "MINOR", "MAJOR"}
    hint = p.inner_text("#models-in-session")
    assert "2 of 3 modes tracked" in hint
    # The trend shows a tracked mode, not the greyed one.
    assert p.locator("[data-testid=mode-table] tr.selected").get_attribute("data-tracked") == "true"
    tab.screenshot("untracked")
    remove_model(server, mid)  # the e2e server is shared: leave it without this model
