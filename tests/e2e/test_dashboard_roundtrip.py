"""Round trips in the dashboard (issue 15): a downloaded model uploads again, recordings are
dropped on their own zone (kind and size checked before anything is sent), the HSV panel
always shows Hankel singular values and compares the session's models in their colours.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from e2e_support import Page, Server, model_document, upload_recording, write_ambient_recording

pytestmark = pytest.mark.e2e

FREQS_HZ = (0.5, 1.3)
DAMPING = (0.02, 0.03)

_DROP = """([name, b64, testid]) => {
    const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
    const dt = new DataTransfer();
    dt.items.add(new File([bytes], name, { type: "application/octet-stream" }));
    const ev = new DragEvent("drop", { dataTransfer: dt, bubbles: true, cancelable: true });
    document.querySelector(`[data-testid=${testid}]`).dispatchEvent(ev);
}"""


def _drop(page: Any, testid: str, name: str, data: bytes) -> None:
    page.evaluate(_DROP, [name, base64.b64encode(data).decode(), testid])


def _posts(page: Any, path: str) -> list[str]:
    """Collect the URLs of the POST requests to ``path`` the page sends from now on."""
    seen: list[str] = []
    page.on(
        "request",
        lambda r: seen.append(r.url) if r.method == "POST" and r.url.endswith(path) else None,
    )
    return seen


def test_a_downloaded_model_uploads_again_as_it_is(
    dashboard: Page, server: Server, tmp_path: Path
) -> None:
    doc = model_document(name="e2e round trip")
    first = server.http.post("/api/models", json=doc).json()
    page = dashboard.page
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    link = page.locator(
        f"[data-testid=model-list] tr[data-model='{first['id']}'] [data-testid=download-model]"
    )
    with page.expect_download() as dl:
        link.click()
    saved = tmp_path / dl.value.suggested_filename
    dl.value.save_as(saved)
    assert saved.suffix == ".json"
    assert json.loads(saved.read_text())["summary"]["id"] == first["id"]  # GET's answer
    before = {m["id"] for m in server.http.get("/api/models").json()}
    page.set_input_files("[data-testid=model-file]", str(saved))
    page.locator("[data-testid=upload-msg].ok").wait_for()
    new = [m for m in server.http.get("/api/models").json() if m["id"] not in before]
    assert len(new) == 1
    again = server.http.get(f"/api/models/{new[0]['id']}").json()
    for k in ("A", "B", "C", "D", "K", "noise_covariance"):
        np.testing.assert_array_equal(again["document"][k], doc[k], err_msg=k)
    assert {**again["summary"], "id": ""} == {**first, "id": ""}
    page.locator(f"[data-testid=model-list] tr[data-model='{new[0]['id']}']").wait_for()
    dashboard.screenshot("re-uploaded")
    assert [e for e in dashboard.errors if "Failed to load resource" not in e] == []


def test_an_mcap_dropped_becomes_a_recording(
    dashboard: Page, server: Server, tmp_path: Path
) -> None:
    path = write_ambient_recording(
        tmp_path / "dropped_rec.mcap", freqs_hz=FREQS_HZ, damping=DAMPING, duration_s=60.0
    )
    page = dashboard.page
    model_posts = _posts(page, "/api/models")
    # On the model zone it is refused at once, and nothing is sent.
    _drop(page, "dropzone", path.name, path.read_bytes())
    msg = page.locator("[data-testid=upload-msg].error")
    msg.wait_for()
    assert "dropped_rec.mcap is a recording, not a model" in msg.inner_text()
    assert model_posts == []
    # On the recordings zone it becomes a recording, in the source and identification lists.
    _drop(page, "rec-dropzone", path.name, path.read_bytes())
    page.locator("[data-testid=rec-msg].ok").wait_for()
    recs = [r for r in server.http.get("/api/recordings").json() if "dropped_rec" in r["name"]]
    assert len(recs) == 1
    rid = recs[0]["id"]
    assert recs[0]["duration_s"] == pytest.approx(60.0, abs=0.1)
    page.wait_for_selector(f"[data-testid=source-select] option[value='{rid}']", state="attached")
    assert page.input_value("[data-testid=source-select]") == rid
    selected = page.evaluate(
        "() => [...document.querySelector('[data-testid=ident-recordings]').selectedOptions]"
        ".map((o) => o.value)"
    )
    assert rid in selected
    dashboard.screenshot("recording-dropped")
    assert [e for e in dashboard.errors if "Failed to load resource" not in e] == []


def test_a_file_above_the_limit_is_refused_before_it_is_sent(
    dashboard: Page, server: Server
) -> None:
    limit = server.http.get("/api/health").json()["max_upload_bytes"]
    assert limit > 0
    page = dashboard.page
    # The server's limit, as it advertises it, is what the dashboard checks against; a
    # small one stands in for it here (a file of 512 MiB would not fit in a test).
    page.route(
        "**/api/health",
        lambda route: route.fulfill(
            json={**server.http.get("/api/health").json(), "max_upload_bytes": 1000}
        ),
    )
    rec_posts = _posts(page, "/api/recordings")
    model_posts = _posts(page, "/api/models")
    _drop(page, "rec-dropzone", "big.mcap", b"\0" * 5000)
    msg = page.locator("[data-testid=rec-msg].error")
    msg.wait_for()
    assert "big.mcap has 5.00 kB, above this server's upload limit of 1.00 kB" in msg.inner_text()
    _drop(page, "dropzone", "big.json", b" " * 5000)
    page.locator("[data-testid=upload-msg].error").wait_for()
    assert "above this server's upload limit" in page.inner_text("[data-testid=upload-msg]")
    # A frame file needs its suspension first; a model file is not a recording.
    _drop(page, "rec-dropzone", "frames.gwf", b"\0" * 10)
    page.wait_for_function(
        "() => document.querySelector('[data-testid=rec-msg]').textContent"
        ".includes('frames.gwf is a frame file: type its suspension')"
    )
    _drop(page, "rec-dropzone", "m.json", b"{}")
    page.wait_for_function(
        "() => document.querySelector('[data-testid=rec-msg]').textContent"
        ".includes('m.json is a model file')"
    )
    assert rec_posts == []
    assert model_posts == []


@pytest.mark.slow
def test_hsv_compares_the_session_models_by_their_hankel_values(
    dashboard: Page, server: Server, tmp_path: Path
) -> None:
    docs = [
        model_document(FREQS_HZ, DAMPING, name="e2e hsv A"),
        model_document((0.4, 1.1), (0.05, 0.05), name="e2e hsv B"),
    ]
    models = [server.http.post("/api/models", json=d).json() for d in docs]
    rec = upload_recording(
        server,
        write_ambient_recording(
            tmp_path / "hsv.mcap", freqs_hz=FREQS_HZ, damping=DAMPING, duration_s=600.0
        ),
    )
    page = dashboard.page
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    page.wait_for_selector(f"[data-testid=source-select] option[value='{rec}']", state="attached")
    page.select_option("[data-testid=source-select]", rec)
    ids = {m["id"] for m in models}
    for box in page.locator("[data-testid=model-list] tr[data-model] input[type=checkbox]").all():
        box.set_checked(box.locator("xpath=ancestor::tr").get_attribute("data-model") in ids)
    page.click("[data-testid=start]")
    page.wait_for_selector("[data-testid=connection]:text('connected')")
    got = page.wait_for_function(
        """() => {
            const g = document.querySelector("[data-testid=hsv-plot]");
            const t = (g && g.data) || [];
            return t.length === 2 && g.layout.showlegend
                ? t.map((x) => ({ name: x.name, y: x.y, color: x.line.color })) : null;
        }"""
    ).json_value()
    by_name = {t["name"]: t for t in got}
    assert set(by_name) == {"e2e hsv A", "e2e hsv B"}
    for m in models:
        np.testing.assert_allclose(by_name[m["name"]]["y"], m["hankel_singular_values"], rtol=1e-6)
    assert by_name["e2e hsv A"]["color"] != by_name["e2e hsv B"]["color"]
    assert page.inner_text("[data-testid=hsv-name]") == "Hankel singular values"
    assert "2 models compared" in page.inner_text("[data-testid=hsv-title]")
    # Uploaded models have no identification view.
    assert page.is_disabled("[data-testid=hsv-identification]")
    dashboard.screenshot("hsv-compared")
    page.click("[data-testid=stop]")
    page.wait_for_selector("[data-testid=session-state]:text('no session')")
    assert [e for e in dashboard.errors if "Failed to load resource" not in e] == []
