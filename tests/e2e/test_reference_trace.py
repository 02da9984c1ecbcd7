"""A stored diaggui reference is the Bode matrix's third trace, picked from the panel's list."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from dtt_helpers import dtt_xml
from e2e_support import Page, Server, model_document

from recordings.importers import channel_map_from_pattern

pytestmark = pytest.mark.e2e

OUTPUTS = ("xLvdt", "zLvdt", "tyLvdt")


def _model_h(doc: dict[str, Any], freq_hz: np.ndarray) -> np.ndarray:
    """H(e^{jwT}) = C (zI - A)^-1 B + D of a model document, (outputs, inputs, freq)."""
    A, B, C, D = (np.asarray(doc[k], dtype=float) for k in "ABCD")
    z = np.exp(2j * np.pi * freq_hz / doc["sample_rate_hz"])
    n = A.shape[0]
    return np.stack([C @ np.linalg.solve(zk * np.eye(n) - A, B) + D for zk in z], axis=-1)


def _traces(page: Any) -> list[dict[str, Any]]:
    return list(
        page.evaluate(
            """() => document.querySelector("[data-testid=bode-plot]").data
                .filter((t) => (t.name || "").startsWith("reference "))
                .map((t) => ({ name: t.name, x: t.x, y: t.y, dash: t.line.dash }))"""
        )
    )


def test_a_reference_is_drawn_beside_the_model_with_its_name(
    dashboard: Page, server: Server
) -> None:
    doc = model_document(name="e2e reference model")
    r = server.http.post("/api/models", json=doc)
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    # The reference: what someone measured by hand, twice the model's response, with a
    # phase shift, so that its trace cannot be mistaken for the model's line.
    cmap = channel_map_from_pattern("WE")
    freq = np.linspace(0.05, 5.0, 60)
    h = _model_h(doc, freq)[:, 0] * 2.0 * np.exp(1j * np.pi / 6)
    responses = {cmap[o]: h[k] for k, o in enumerate(OUTPUTS)}
    xml = dtt_xml(freq, cmap["xCorr"], responses, {c: np.full(freq.size, 0.95) for c in responses})
    r = server.http.post(
        "/api/references",
        files={"file": ("after_quake.xml", xml, "application/xml")},
        data={"suspension": "WE"},
    )
    assert r.status_code == 201, r.text
    rid = r.json()["id"]

    page = dashboard.page
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    page.click(f"[data-testid=model-list] tr[data-model='{mid}'] td.name")
    page.wait_for_function(
        """() => document.querySelector("[data-testid=bode-title]").textContent
            .includes("e2e reference model")"""
    )
    pick = page.locator("[data-testid=bode-reference]")
    # The list offers the stored reference under its name and suspension.
    page.wait_for_function(
        "(id) => [...document.querySelectorAll('[data-testid=bode-reference] option')]"
        ".some((o) => o.value === id)",
        arg=rid,
    )
    assert "after_quake.xml (WE)" in pick.inner_text()
    assert _traces(page) == []
    pick.select_option(rid)
    page.wait_for_function(
        """() => document.querySelector("[data-testid=bode-plot]").data
            .filter((t) => (t.name || "").startsWith("reference ")).length === 3"""
    )
    title = page.inner_text("[data-testid=bode-title]")
    assert "reference after_quake.xml" in title
    assert "e2e reference model" in title
    traces = _traces(page)
    assert sorted(t["name"] for t in traces) == sorted(
        f"reference after_quake.xml xCorr→{o}" for o in OUTPUTS
    )
    for t in traces:
        k = OUTPUTS.index(t["name"].split("→")[1])
        assert t["dash"] == "dash"
        np.testing.assert_allclose(t["x"], freq, rtol=1e-6)
        np.testing.assert_allclose(t["y"], np.abs(h[k]), rtol=1e-5)
    # The model's line is still there, in the same cells (model, reference; no session).
    names = page.evaluate(
        "() => document.querySelector('[data-testid=bode-plot]').data.map((t) => t.name)"
    )
    assert sorted(n for n in names if n and n.startswith("model ")) == sorted(
        f"model xCorr→{o}" for o in OUTPUTS
    )
    dashboard.screenshot("reference")

    # Phase: the reference's own, 30 degrees ahead of the model's.
    page.click("#bode-card .seg button[data-q=phase_deg]")
    page.wait_for_function(
        """() => document.querySelector("[data-testid=bode-plot]").data
            .some((t) => (t.name || "").startsWith("reference ") && t.y.some((v) => v < -1e-9))"""
    )
    for t in _traces(page):
        k = OUTPUTS.index(t["name"].split("→")[1])
        y = np.asarray([np.nan if v is None else v for v in t["y"]], dtype=float)
        x = np.asarray(t["x"], dtype=float)
        keep = np.isfinite(y)  # breaks at the wraps are nulls
        idx = np.abs(freq[:, None] - x[keep]).argmin(axis=0)  # x holds float32 frequencies
        want = np.degrees(np.angle(h[k][idx]))
        np.testing.assert_allclose(y[keep], want, atol=1e-3)

    # "no reference" takes the third trace away again.
    pick.select_option("")
    page.wait_for_function(
        """() => !document.querySelector("[data-testid=bode-plot]").data
            .some((t) => (t.name || "").startsWith("reference "))"""
    )
    assert "after_quake" not in page.inner_text("[data-testid=bode-title]")
    assert dashboard.errors == []
