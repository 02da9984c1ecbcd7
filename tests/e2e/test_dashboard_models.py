"""The dashboard loads cleanly; model uploads show the server's answer; identification runs."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from e2e_support import Page, Server, model_document, write_ambient_recording

pytestmark = pytest.mark.e2e


def test_page_loads_without_console_errors(dashboard: Page) -> None:
    page = dashboard.page
    # Every panel is there and Plotly (served from the plotly package) drew its figures.
    for testid in ("mode-table", "trend-plot", "bode-plot", "hsv-plot", "modal-plot", "dropzone"):
        assert page.locator(f"[data-testid={testid}]").is_visible(), testid
    assert page.evaluate("typeof Plotly") == "object"
    page.wait_for_selector("[data-testid=trend-plot] .main-svg")
    assert page.inner_text("[data-testid=connection]") == "offline"
    columns = (
        "() => getComputedStyle(document.getElementById('grid'))"
        ".gridTemplateColumns.split(' ').length"
    )
    assert page.evaluate(columns) == 2  # 1280x800: two columns of panels
    dashboard.screenshot("loaded")
    # A wall display gets three columns and larger text, still without errors.
    page.set_viewport_size({"width": 2560, "height": 1440})
    page.wait_for_function(f"() => ({columns})() === 3")
    # The figures' sentences (no model, no session yet) grow with the page's text, all of them.
    page.wait_for_function(
        """() => {
            const root = parseFloat(getComputedStyle(document.documentElement).fontSize);
            return ["trend-plot", "bode-plot", "hsv-plot", "modal-plot"].every((id) => {
                const g = document.querySelector(`[data-testid=${id}]`);
                const a = (g.layout && g.layout.annotations) || [];
                return a.length && a.every((x) => x.font.size >= 0.9 * root);
            });
        }"""
    )
    dashboard.screenshot("wall")
    assert dashboard.errors == []


def test_invalid_upload_shows_the_server_message(dashboard: Page, server: Server) -> None:
    bad = {"format": "modescope.model/1", "name": "broken", "A": [[0.5, 0.1], [0.0]]}
    text = json.dumps(bad)
    # The oracle: what the server itself says about this file.
    r = server.http.post(
        "/api/models", files={"file": ("broken.json", text.encode(), "application/json")}
    )
    assert r.status_code in (400, 415, 422), r.text
    detail = r.json()["detail"]
    assert isinstance(detail, str)
    assert detail

    page = dashboard.page
    page.set_input_files(
        "[data-testid=model-file]",
        files=[{"name": "broken.json", "mimeType": "application/json", "buffer": text.encode()}],
    )
    msg = page.locator("[data-testid=upload-msg].error")
    msg.wait_for()
    assert msg.inner_text() == detail
    assert msg.get_attribute("data-status") == str(r.status_code)
    dashboard.screenshot("refused")


def test_valid_upload_by_drag_and_drop_appears_in_the_list(dashboard: Page, server: Server) -> None:
    doc = model_document(name="e2e dropped model")
    page = dashboard.page
    transfer = page.evaluate_handle(
        """(text) => {
            const dt = new DataTransfer();
            dt.items.add(new File([text], "dropped.json", { type: "application/json" }));
            return dt;
        }""",
        json.dumps(doc),
    )
    page.dispatch_event("[data-testid=dropzone]", "drop", {"dataTransfer": transfer})
    page.locator("[data-testid=upload-msg].ok").wait_for()
    models = server.http.get("/api/models").json()
    mine = [m for m in models if m.get("name") == "e2e dropped model"]
    assert len(mine) == 1
    row = page.locator(f"[data-testid=model-list] tr[data-model='{mine[0]['id']}']")
    row.wait_for()
    cells = row.locator("td").all_inner_texts()
    assert "e2e dropped model" in cells
    assert str(mine[0]["order"]) in cells  # order 4, from the server's summary
    assert str(len(mine[0]["modes"])) in cells
    # The HSV panel shows the uploaded model's Hankel singular values.
    page.wait_for_function(
        """(n) => {
            const g = document.querySelector("[data-testid=hsv-plot]");
            return g && g.data && g.data.length > 0 && g.data[0].y.length === n;
        }""",
        arg=len(mine[0]["hankel_singular_values"]),
    )
    dashboard.screenshot("accepted")
    assert [e for e in dashboard.errors if "Failed to load resource" not in e] == []


@pytest.mark.slow
def test_identification_from_a_recording_shows_progress_and_the_model(
    dashboard: Page, server: Server, tmp_path: Path
) -> None:
    freqs_hz, damping = (0.5, 1.3), (0.02, 0.03)
    rec_path = write_ambient_recording(
        tmp_path / "experiment.mcap",
        freqs_hz=freqs_hz,
        damping=damping,
        duration_s=600.0,
        excitation_rms=1.0,
        seed=4,
    )
    with rec_path.open("rb") as f:
        r = server.http.post("/api/recordings", files={"file": ("experiment.mcap", f)})
    assert r.status_code == 201, r.text
    rec = r.json()["id"]
    page = dashboard.page
    page.reload()  # the recording list is read at load
    page.wait_for_selector("body[data-ready='1']")
    page.select_option("[data-testid=ident-recordings]", [rec])
    page.fill("#ident-order", "4")
    page.click("[data-testid=ident-start]")
    page.locator("[data-testid=ident-msg].ok").wait_for(timeout=120_000)
    assert page.evaluate("document.querySelector('[data-testid=ident-progress]').value") == 1
    models = server.http.get("/api/models").json()
    # The dashboard names the identification after its recording and order.
    mine = [m for m in models if "experiment.mcap" in m["name"] and m["order"] == 4]
    assert mine, models
    model = mine[-1]
    row = page.locator(f"[data-testid=model-list] tr[data-model='{model['id']}']")
    row.wait_for()
    assert "4" in row.locator("td").all_inner_texts()
    # The plant's two modes, found again (tolerance: a 600 s record, damping 2-3 %).
    found = sorted(m["frequency_hz"] for m in model["modes"])
    assert found == pytest.approx(list(freqs_hz), rel=0.02)
    # The explanation sits under the recordings list: the list keeps its width (it was
    # squeezed to ~20 px beside a long sentence).
    width = page.locator("[data-testid=ident-recordings]").bounding_box()["width"]
    assert width > 200, width
    # The HSV panel shows the model's Hankel singular values, as for any model ...
    page.wait_for_function(
        """(hsv) => {
            const g = document.querySelector("[data-testid=hsv-plot]");
            return g && g.data && g.data.length === 1 && !(g.layout.shapes || []).length
                && g.data[0].y.length === hsv.length
                && g.data[0].y.every((v, i) => Math.abs(v / hsv[i] - 1) < 1e-6);
        }""",
        arg=model["hankel_singular_values"],
    )
    assert page.inner_text("[data-testid=hsv-name]") == "Hankel singular values"
    # ... and, in their own labelled view, the subspace singular values with the chosen
    # order marked between 4 and 5 (Fig. 4).
    page.click("[data-testid=hsv-identification]")
    page.wait_for_function(
        """() => {
            const g = document.querySelector("[data-testid=hsv-plot]");
            return g && g.layout && (g.layout.shapes || []).some((s) => s.x0 === 4.5);
        }"""
    )
    assert page.inner_text("[data-testid=hsv-name]") == "Identification singular values"
    assert "order 4 chosen" in page.inner_text("[data-testid=hsv-title]")
    dashboard.screenshot("identified")
    assert [e for e in dashboard.errors if "Failed to load resource" not in e] == []


# Fifteen lightly damped modes, 34 % apart (a 30-state model like the demo's).
FIFTEEN_HZ = tuple(float(f) for f in np.geomspace(0.05, 3.0, 15))


def _model_bode(doc: dict[str, Any], freq_hz: np.ndarray) -> np.ndarray:
    """|C (zI - A)^-1 B + D| at z = exp(2 pi i f dt): the independent oracle, (p, m, F)."""
    A, B, C, D = (np.asarray(doc[k], dtype=float) for k in "ABCD")
    z = np.exp(2j * np.pi * freq_hz / doc["sample_rate_hz"])
    n = A.shape[0]
    H = np.stack([C @ np.linalg.solve(zk * np.eye(n) - A, B) + D for zk in z], axis=-1)
    return np.abs(H)


def test_a_model_shows_its_bode_matrix_and_fig6_before_any_session(
    dashboard: Page, server: Server
) -> None:
    doc = model_document(FIFTEEN_HZ, (0.01,) * 15, name="e2e fifteen modes")
    r = server.http.post("/api/models", json=doc)
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    page = dashboard.page
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    page.click(f"[data-testid=model-list] tr[data-model='{mid}'] td.name")
    # Fig. 3 for the model alone: the 3x3 grid (rows excitations, columns sensors), lines only,
    # the xCorr row drawn and the two excitations this model has no input for left empty.
    page.wait_for_function(
        """() => {
            const g = document.querySelector("[data-testid=bode-plot]");
            const title = document.querySelector("[data-testid=bode-title]").textContent;
            return title.includes("e2e fifteen modes") && g && g.data
                && g.data.some((t) => t.mode === "lines" && t.y.some((v) => v));
        }"""
    )
    bode = page.evaluate(
        """() => {
        const g = document.querySelector("[data-testid=bode-plot]");
        return {
            axes: Object.keys(g.layout).filter((k) => /^xaxis\\d*$/.test(k)).length,
            traces: g.data.filter((t) => t.y.some((v) => v !== null))
                .map((t) => ({ mode: t.mode, name: t.name, x: t.x, y: t.y })),
            empty: g.layout.annotations.map((a) => a.text).filter((t) => t.startsWith("no ")),
            title: document.querySelector("[data-testid=bode-title]").textContent,
        };
    }"""
    )
    assert bode["axes"] == 9
    assert sorted(bode["empty"]) == ["no tyCorr model"] * 3 + ["no zCorr model"] * 3
    assert {t["mode"] for t in bode["traces"]} == {"lines"}
    names = sorted(t["name"] for t in bode["traces"])
    assert names == sorted(f"model xCorr→{o}" for o in ("xLvdt", "zLvdt", "tyLvdt"))
    assert "e2e fifteen modes" in bode["title"]
    for t in bode["traces"]:
        out = ("xLvdt", "zLvdt", "tyLvdt").index(t["name"].split("→")[1])
        want = _model_bode(doc, np.asarray(t["x"]))[out, 0]
        np.testing.assert_allclose(t["y"], want, rtol=1e-4)

    # Fig. 6: one trace per mode from xCorr, each peaking at its own mode's frequency.
    page.wait_for_function(
        """(n) => {
            const g = document.querySelector("[data-testid=modal-plot]");
            return g && g.data && g.data.filter((t) => (t.xaxis || "x") === "x").length === n;
        }""",
        arg=len(FIFTEEN_HZ),
    )
    traces = page.evaluate(
        """() => document.querySelector("[data-testid=modal-plot]").data
            .filter((t) => (t.xaxis || "x") === "x")
            .map((t) => ({ name: t.name, peak: t.x[t.y.indexOf(Math.max(...t.y))],
                           width: t.line.width, opacity: t.opacity ?? 1 }))"""
    )
    by_name = {t["name"]: t for t in traces}
    assert len(by_name) == len(FIFTEEN_HZ)
    for name, t in by_name.items():
        # Each trace is named "mode k  f Hz", f from the model (3 digits).
        m = re.fullmatch(r"mode (\d+)  ([\d.]+) Hz", name)
        assert m, name
        f0 = FIFTEEN_HZ[int(m.group(1))]
        assert float(m.group(2)) == pytest.approx(f0, rel=5e-3)
        assert t["peak"] == pytest.approx(f0, rel=0.05)
    # A compact legend: one chip per mode, named as the trace; clicking one draws it bold.
    chips = page.locator("[data-testid=modal-legend] .chip")
    assert chips.count() == len(FIFTEEN_HZ)
    squeeze = lambda s: " ".join(s.split())  # noqa: E731 (rendered text collapses spaces)
    assert sorted(map(squeeze, chips.all_inner_texts())) == sorted(map(squeeze, by_name))
    chips.nth(7).click()
    page.locator("[data-testid=modal-legend] .chip.on[data-mode='7']").wait_for()
    styled = page.evaluate(
        """() => document.querySelector("[data-testid=modal-plot]").data
            .filter((t) => (t.xaxis || "x") === "x")
            .map((t) => [t.name, t.line.width, t.opacity ?? 1])"""
    )
    bold = max(styled, key=lambda t: t[1])
    assert bold[0].startswith("mode 7 ")
    assert all(w < bold[1] and o < 1 for n, w, o in styled if n != bold[0])
    # Fig. 4 of the same model.
    hsv_n = page.evaluate("() => document.querySelector('[data-testid=hsv-plot]').data[0].y.length")
    assert hsv_n == len(r.json()["hankel_singular_values"])
    dashboard.screenshot("model-plots")
    assert [e for e in dashboard.errors if "Failed to load resource" not in e] == []


def test_the_source_selector_shows_full_names_and_lengths(
    dashboard: Page, server: Server, tmp_path: Path
) -> None:
    name = "WE_ambient_2026-12-13_night_shift_IP_temperature_drift_check.mcap"
    path = write_ambient_recording(
        tmp_path / name, freqs_hz=(0.5, 1.3), damping=(0.02, 0.03), duration_s=90.0
    )
    with path.open("rb") as f:
        r = server.http.post("/api/recordings", files={"file": (name, f)})
    assert r.status_code == 201, r.text
    rec = r.json()["id"]
    page = dashboard.page
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    page.select_option("[data-testid=source-select]", rec)
    seen = page.evaluate(
        """() => {
        const sel = document.querySelector("[data-testid=source-select]");
        const text = sel.selectedOptions[0].textContent;
        const ctx = document.createElement("canvas").getContext("2d");
        const cs = getComputedStyle(sel);
        ctx.font = `${cs.fontSize} ${cs.fontFamily}`;
        return { text, need: ctx.measureText(text).width, have: sel.clientWidth };
    }"""
    )
    assert seen["text"] == f"{name} · WE · 1 min 30 s"
    # Not cut off at 1280x800: the box is wider than its text (plus the arrow's room).
    assert seen["have"] >= seen["need"] + 10, seen
    dashboard.screenshot("source")
    assert dashboard.errors == []
