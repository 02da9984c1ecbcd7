"""The modes panel says, per mode, whether the LVDT and the accelerometer observers agree.

A two-mode plant read by LVDTs (``C q``) and by accelerometers (``C q''``), its two models
(each with its Riccati gain), and two recordings: the accelerometers calibrated, and off by
30 %. The rows of both models show the verdict in a word and a glyph; the miscalibrated
one raises a ``sensor_disagreement`` alarm, never a frequency or damping alarm.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from acc_plant import FS, two_mode_document, two_mode_signals
from e2e_support import Page, Server, upload_recording

pytestmark = [pytest.mark.e2e, pytest.mark.slow]


def _recording(path: Path, acc_gain: float, duration_s: float = 900.0) -> Path:
    from recordings import RecordingWriter

    with RecordingWriter(path, suspension="WE", sample_rate_hz=FS) as w:
        w.write_block(1_700_000_000_000_000_000, two_mode_signals(duration_s, acc_gain))
    return path


@pytest.fixture(scope="module")
def setup(server: Server, tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    ids = {}
    for sensor in ("lvdt", "acc"):
        r = server.http.post("/api/models", json=two_mode_document(sensor))
        assert r.status_code == 201, r.text
        ids[sensor] = str(r.json()["id"])
    d = tmp_path_factory.mktemp("agreement")
    ids["calibrated"] = upload_recording(server, _recording(d / "calibrated.mcap", 1.0))
    ids["off"] = upload_recording(server, _recording(d / "off30.mcap", 1.3))
    yield ids
    for key in ("lvdt", "acc"):  # the shared e2e server's other tests see no extra model
        server.http.delete(f"/api/models/{ids[key]}")


def _replay(tab: Page, ids: dict[str, str], recording: str) -> str:
    p = tab.page
    p.reload()
    p.wait_for_selector("body[data-ready='1']")
    p.wait_for_selector(
        f"[data-testid=source-select] option[value='{recording}']", state="attached"
    )
    p.select_option("[data-testid=source-select]", recording)
    p.select_option("[data-testid=speed-select]", "0")
    for box in p.locator("[data-testid=model-list] tr[data-model] input[type=checkbox]").all():
        model = box.locator("xpath=ancestor::tr").get_attribute("data-model")
        box.set_checked(model in (ids["lvdt"], ids["acc"]))
    p.click("[data-testid=start]")
    p.wait_for_selector("[data-testid=connection]:text('connected')")
    sid = str(p.evaluate("() => window.modescope.sessionId()"))
    p.wait_for_selector("[data-testid=session-state]:text('finished')", timeout=120_000)
    return sid


def _cells(tab: Page, want: str) -> list[dict[str, Any]]:
    """The sensors cells of every mode row, once all four rows show ``want``."""
    tab.page.wait_for_function(
        """(want) => {
            const sel = "[data-testid=mode-table] tbody td.col-agree";
            const cells = [...document.querySelectorAll(sel)];
            return cells.length === 4 && cells.every((td) => td.dataset.agreement === want);
        }""",
        arg=want,
        timeout=30_000,
    )
    return list(
        tab.page.evaluate(
            """() => [...document.querySelectorAll("[data-testid=mode-table] tbody tr")]
            .map((tr) => {
                const td = tr.querySelector("td.col-agree");
                return { model: tr.dataset.model, mode: Number(tr.dataset.mode),
                         text: td.textContent, title: td.title,
                         shown: getComputedStyle(td).display !== "none" };
            })"""
        )
    )


@pytest.fixture
def tab(dashboard: Page) -> Iterator[Page]:
    yield dashboard
    if dashboard.page.is_enabled("[data-testid=stop]"):
        dashboard.page.click("[data-testid=stop]")


def test_calibrated_sensors_agree_on_every_mode(
    tab: Page, setup: dict[str, str], server: Server
) -> None:
    sid = _replay(tab, setup, setup["calibrated"])
    rows = _cells(tab, "agree")
    assert {r["model"] for r in rows} == {setup["lvdt"], setup["acc"]}
    assert all(r["text"] == "✓ agree" and r["shown"] for r in rows), rows
    assert all("amplitude ratio" in r["title"] for r in rows)
    tab.screenshot("agree")
    kinds = {a["kind"] for a in server.http.get(f"/api/sessions/{sid}/alarms").json()}
    assert "sensor_disagreement" not in kinds
    assert tab.errors == []


def test_an_accelerometer_off_by_30_percent_disagrees_and_alarms(
    tab: Page, setup: dict[str, str], server: Server
) -> None:
    sid = _replay(tab, setup, setup["off"])
    rows = _cells(tab, "disagree")
    assert all(r["text"] == "✗ disagree" for r in rows), rows
    ratios = [float(re.search(r"amplitude ratio ([0-9.]+)", r["title"])[1]) for r in rows]  # type: ignore[index]
    assert all(1.2 < x < 1.4 for x in ratios), rows
    tab.screenshot("disagree")
    alarms = server.http.get(f"/api/sessions/{sid}/alarms").json()
    sensor = [a for a in alarms if a["kind"] == "sensor_disagreement"]
    assert {a["mode"] for a in sensor} == {0, 1}
    assert all(a["state"] == "firing" and a["severity"] == "MINOR" for a in sensor), sensor
    assert all(setup["lvdt"] in a["message"] and setup["acc"] in a["message"] for a in sensor)
    assert not [a for a in alarms if a["kind"] in ("frequency", "damping")]
    assert tab.errors == []
