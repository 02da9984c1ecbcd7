"""The Compare panel: WE beside WI as in the paper's Figs. 3, 4, 6 and the matched mode table."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from e2e_support import Page, Server, model_document
from lqg_plant import plant_model

from observer import model_to_document
from recordings.sim import superattenuator_plant

pytestmark = pytest.mark.e2e

AXE = Path(__file__).resolve().parents[1] / "node" / "node_modules" / "axe-core" / "axe.min.js"
# every text of the panel with text of its own, in px (the page's floor is 13 px)
_TEXT_PX = """() => [...document.querySelectorAll('#compare-card *')]
    .filter((e) => [...e.childNodes].some((c) => c.nodeType === 3 && c.textContent.trim())
        && e.getClientRects().length)
    .map((e) => parseFloat(getComputedStyle(e).fontSize))"""


def _add(server: Server, doc: dict) -> str:
    r = server.http.post("/api/models", json=doc)
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


@pytest.fixture(scope="module")
def we_wi(server: Server) -> Iterator[tuple[str, str]]:
    ids = []
    for seed, susp in ((0, "WE"), (1, "WI")):
        doc = model_to_document(plant_model(superattenuator_plant(seed)), suspension=susp)
        doc["name"] = f"e2e compare {susp}"
        ids.append(_add(server, doc))
    yield ids[0], ids[1]
    # the e2e server is shared by every module: leave it without these models
    for mid in ids:
        assert server.http.delete(f"/api/models/{mid}").status_code == 204


def _axe_serious(page: Any) -> list[dict[str, Any]]:
    """Serious and critical axe-core findings inside the Compare panel."""
    if not AXE.is_file():
        pytest.fail("tests/node/node_modules/axe-core is missing: run `make node-deps`")
    page.add_script_tag(path=str(AXE))
    result = page.evaluate(
        "async () => await axe.run('#compare-card', { resultTypes: ['violations'] })"
    )
    return [
        {"id": v["id"], "nodes": [n["target"] for n in v["nodes"]][:5]}
        for v in result["violations"]
        if v["impact"] in ("serious", "critical")
    ]


def _legend(page, testid: str) -> list[str]:
    return [
        t or "" for t in page.locator(f"[data-testid={testid}] .legendtext").all_text_contents()
    ]


def _open_we_dashboard(page: Any, server: Server) -> None:
    """WE's dashboard: with a WI model on the server, `/` is the fleet page (two suspensions)."""
    page.goto(server.base_url + "/?suspension=WE")
    page.wait_for_selector("body[data-ready='1']")
    page.locator("[data-testid=model-list]").wait_for()


def test_compare_we_with_wi_from_the_models_panel(
    dashboard: Page, server: Server, we_wi: tuple[str, str]
) -> None:
    page = dashboard.page
    _open_we_dashboard(page, server)
    a, b = we_wi
    # WE in focus in the models list, then Compare… by the keyboard: A is the model in focus
    row = page.locator(f"[data-testid=model-list] tr[data-model='{a}']")
    row.wait_for(timeout=20_000)
    row.focus()
    page.keyboard.press("Enter")
    page.wait_for_selector(f"[data-testid=model-list] tr.selected[data-model='{a}']")
    page.wait_for_selector(f"[data-testid=cmp-b] option[value='{b}']", state="attached")
    page.focus("[data-testid=compare-open]")
    page.keyboard.press("Enter")
    assert page.evaluate("document.activeElement.id") == "cmp-b"
    assert page.input_value("[data-testid=cmp-a]") == a
    page.select_option("[data-testid=cmp-b]", b)
    pairs = page.locator("[data-testid=cmp-pair]")
    pairs.nth(14).wait_for(timeout=30_000)
    assert pairs.count() == 15
    assert page.locator("[data-testid=cmp-unmatched-a], [data-testid=cmp-unmatched-b]").count() == 0
    # WE's IP-z (mode 0) and IP-x (mode 1) are WI's modes 1 and 0: matched by their shapes
    shown = [pairs.nth(i).get_attribute("data-pair") for i in range(15)]
    assert shown[:2] == ["0:1", "1:0"]
    assert shown[2:] == [f"{i}:{i}" for i in range(2, 15)]
    cells = pairs.nth(1).locator("td").all_inner_texts()
    assert float(cells[1]) == pytest.approx(0.04332, abs=1e-4)  # WE's IP-x
    assert float(cells[4]) == pytest.approx(0.03886, abs=1e-4)  # WI's IP-x
    assert float(cells[8]) > 0.9  # MAC
    assert "15 matched, 0 only in A, 0 only in B" in page.inner_text(
        "[data-testid=cmp-table-title]"
    )
    # both models in every figure's legend: Fig. 4, Fig. 3 and Fig. 6
    for fig in ("cmp-hsv", "cmp-bode", "cmp-modal"):
        legend = _legend(page, fig)
        assert "A: e2e compare WE" in legend, (fig, legend)
        assert "B: e2e compare WI" in legend, (fig, legend)
    # the Bode overlay is the 3 x 3 matrix, each cell with A and B
    assert page.locator("[data-testid=cmp-bode] .cartesianlayer .subplot").count() == 9
    assert page.evaluate("document.querySelector('#cmp-bode').data.length") == 2 + 2 * 9
    # text of the panel and of its figures never below 13 px; nothing serious for axe-core
    px = page.evaluate(_TEXT_PX) + page.evaluate(
        "[...document.querySelectorAll('#compare-card svg text')]"
        ".map((e) => parseFloat(getComputedStyle(e).fontSize))"
    )
    assert len(px) > 100
    assert min(px) >= 13
    assert _axe_serious(page) == []
    dashboard.screenshot("we-wi")
    assert dashboard.errors == []


def test_models_of_other_sensors_show_the_servers_sentence(
    dashboard: Page, server: Server, we_wi: tuple[str, str]
) -> None:
    page = dashboard.page
    _open_we_dashboard(page, server)
    # an accelerometer model against an LVDT model: no sensor in common, no shape to compare
    doc = model_document(name="e2e compare accelerometers")
    doc["outputs"] = ["xAcc", "zAcc", "tyAcc"]
    other = _add(server, doc)
    try:
        page.wait_for_selector(f"[data-testid=cmp-b] option[value='{other}']", state="attached")
        page.select_option("[data-testid=cmp-a]", we_wi[0])
        page.select_option("[data-testid=cmp-b]", other)
        msg = page.locator("[data-testid=cmp-msg].error")
        msg.wait_for(timeout=30_000)
        assert "share no outputs" in msg.inner_text()
        assert "xAcc, zAcc, tyAcc" in msg.inner_text()
        assert page.locator("[data-testid=cmp-result]").is_hidden()
        # a model with itself: every mode matched
        page.select_option("[data-testid=cmp-b]", we_wi[0])
        page.locator("[data-testid=cmp-pair]").nth(14).wait_for(timeout=30_000)
        assert page.locator("[data-testid=cmp-pair]").count() == 15
        assert page.locator("[data-testid=cmp-msg].error").count() == 0
        # WE against WI under a tight gate (typed, then Tab): the IP pairs (10 % apart) part
        page.select_option("[data-testid=cmp-b]", we_wi[1])
        page.locator("[data-testid=cmp-pair]").nth(14).wait_for(timeout=30_000)
        page.fill("[data-testid=cmp-gate]", "0.05")
        page.keyboard.press("Tab")
        page.locator("[data-testid=cmp-unmatched-a]").first.wait_for(timeout=30_000)
        n_pairs = page.locator("[data-testid=cmp-pair]").count()
        n_only_a = page.locator("[data-testid=cmp-unmatched-a]").count()
        assert n_pairs + n_only_a == 15
        assert n_only_a >= 2
        assert page.locator("[data-testid=cmp-unmatched-b]").count() == n_only_a
        assert f"{n_pairs} matched, {n_only_a} only in A" in page.inner_text(
            "[data-testid=cmp-table-title]"
        )
    finally:
        assert server.http.delete(f"/api/models/{other}").status_code == 204
    assert all("422" in e for e in dashboard.errors), dashboard.errors
