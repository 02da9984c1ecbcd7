"""The dashboard loads cleanly; model uploads show the server's answer; identification runs."""

from __future__ import annotations

import json
from pathlib import Path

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
    # Fig. 4: the subspace singular values with the chosen order marked between 4 and 5.
    page.wait_for_function(
        """() => {
            const g = document.querySelector("[data-testid=hsv-plot]");
            return g && g.layout && (g.layout.shapes || []).some((s) => s.x0 === 4.5);
        }"""
    )
    dashboard.screenshot("identified")
    assert [e for e in dashboard.errors if "Failed to load resource" not in e] == []
