"""The LQG controller panel: choose a model, Design, read damping, margins, RMS, exports."""

from __future__ import annotations

import re
from collections.abc import Iterator

import pytest
from e2e_support import Page, Server
from lqg_plant import plant_model

from observer import model_to_document
from recordings.sim import closed_loop_modes, damping_loops, superattenuator_plant

pytestmark = pytest.mark.e2e

PLANT = superattenuator_plant(0)


@pytest.fixture(scope="module")
def plant_id(server: Server) -> Iterator[str]:
    doc = model_to_document(plant_model(PLANT), suspension="WE")
    doc["name"] = "e2e LQG plant"
    r = server.http.post("/api/models", json=doc)
    assert r.status_code == 201, r.text
    mid = str(r.json()["id"])
    yield mid
    # the e2e server is shared by every module: leave it without this model
    assert server.http.delete(f"/api/models/{mid}").status_code == 204


def _choose(page, model_id: str) -> None:
    page.wait_for_selector(f"[data-testid=ctl-model] option[value='{model_id}']", state="attached")
    page.select_option("[data-testid=ctl-model]", model_id)
    page.wait_for_selector("[data-testid=ctl-weights] tbody tr")


def test_design_shows_damping_margins_rms_and_exports(
    dashboard: Page, server: Server, plant_id: str
) -> None:
    page = dashboard.page
    _choose(page, plant_id)
    # the IP modes (below 0.12 Hz) come with the default target, the others empty
    targets = page.locator("[data-testid=ctl-weights] .ctl-target")
    values = [targets.nth(i).input_value() for i in range(targets.count())]
    assert values[:3] == ["0.15", "0.15", "0.15"]
    assert all(v == "" for v in values[3:])
    page.fill("[data-testid=ctl-rate]", "100")
    page.click("[data-testid=ctl-design]")
    page.wait_for_selector("[data-testid=ctl-result]:not([hidden])", timeout=90_000)
    rows = page.locator("[data-testid=ctl-modes] tbody tr")
    truth = closed_loop_modes(PLANT, damping_loops(PLANT))
    ip = [m for m in PLANT.modes if m.name.startswith("IP-")]
    shown = {}
    for i in range(rows.count()):
        cells = rows.nth(i).locator("td").all_inner_texts()
        shown[int(cells[0])] = cells
    for m in ip:
        _, _, _open, siso, target, lqg = shown[m.index]
        assert float(target) == 0.15
        assert float(lqg) == pytest.approx(0.15, rel=0.1)
        assert float(siso) == pytest.approx(truth[m.index][1], abs=2e-3)
    margins = page.inner_text("[data-testid=ctl-margins]")
    dm = float(re.search(r"disk margin ([0-9.]+)", margins).group(1))
    assert dm >= 0.5
    rms = page.locator("[data-testid=ctl-rms] tbody tr")
    assert rms.count() == 3
    assert rms.nth(2).locator("td").first.inner_text() == "tyLvdt"
    # the export links answer the controller at the chosen rate
    href = page.get_attribute("[data-testid=ctl-sos]", "href")
    assert "rate_hz=100" in href
    sos = server.http.get(href).json()
    assert sos["sample_rate_hz"] == 100.0
    assert len(sos["pairs"]) == 9
    ss = server.http.get(page.get_attribute("[data-testid=ctl-ss]", "href")).json()
    assert ss["format"] == "modescope.controller/1"
    dashboard.screenshot("designed")
    assert dashboard.errors == []


def test_refused_design_shows_the_servers_sentence(
    dashboard: Page, server: Server, plant_id: str
) -> None:
    page = dashboard.page
    _choose(page, plant_id)
    page.locator("[data-testid=ctl-weights] .ctl-target").first.fill("1.5")
    page.click("[data-testid=ctl-design]")
    msg = page.locator("[data-testid=ctl-msg].error")
    msg.wait_for(timeout=60_000)
    assert "(0, 1]" in msg.inner_text()
    assert page.locator("[data-testid=ctl-result]").is_hidden()
    dashboard.screenshot("refused")
    # the browser logs the 422 response itself; nothing else may go wrong
    assert all("422" in e for e in dashboard.errors), dashboard.errors
