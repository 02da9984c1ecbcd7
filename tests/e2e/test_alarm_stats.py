"""The Alarm statistics panel: a drifting replay's alarm shows in its rates and bad actors."""

from __future__ import annotations

from pathlib import Path

import pytest
from e2e_support import Page, Server, model_document, upload_recording, write_ambient_recording

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

FREQS_HZ = (0.5, 1.3)
DAMPING = (0.02, 0.03)


def test_alarm_stats_panel_shows_the_sessions_rates_and_bad_actors(
    server: Server, dashboard: Page, tmp_path: Path
) -> None:
    doc = model_document(FREQS_HZ, DAMPING, name="e2e alarm-stats model")
    r = server.http.post("/api/models", json=doc)
    assert r.status_code == 201, r.text
    model = str(r.json()["id"])
    drift = write_ambient_recording(
        tmp_path / "drift.mcap",
        freqs_hz=FREQS_HZ,
        damping=DAMPING,
        duration_s=900.0,
        drift_from_s=150.0,
        drift_rel=0.08,
        seed=2,
    )
    rec = upload_recording(server, drift)
    p = dashboard.page
    assert "Start a session" in p.inner_text("[data-testid=alarm-stats]")
    p.wait_for_selector(f"[data-testid=source-select] option[value='{rec}']", state="attached")
    p.select_option("[data-testid=source-select]", rec)
    p.select_option("[data-testid=speed-select]", "0")
    for box in p.locator("[data-testid=model-list] tr[data-model] input[type=checkbox]").all():
        box.set_checked(box.locator("xpath=ancestor::tr").get_attribute("data-model") == model)
    p.click("[data-testid=start]")
    p.wait_for_selector("[data-testid=session-state]:text('finished')", timeout=120_000)
    sid = p.evaluate("() => window.modescope.sessionId()")
    stats = server.http.get(f"/api/sessions/{sid}/alarm-stats").json()
    assert stats["alarms"] >= 1  # the 8 % step of mode 0 fired
    # the panel polls every 3 s: it reaches the finished session's final figures
    seen = round(stats["observed_s"])
    p.wait_for_selector(
        f"[data-testid=alarm-stats][data-alarms='{stats['alarms']}'][data-observed='{seen}']"
    )
    assert p.inner_text("[data-testid=astat-alarms]") == str(stats["alarms"])
    assert p.inner_text("[data-testid=astat-peak]") == str(stats["per_10min_peak"])
    per_hour = float(p.inner_text("[data-testid=astat-per-hour]"))
    assert per_hour == pytest.approx(stats["per_hour"], rel=0.01)
    assert per_hour > 1.0  # one alarm or more in 15 min of session time
    rows = p.locator("[data-testid=alarm-bad-actors] tbody tr")
    first = rows.first.inner_text()
    top = stats["bad_actors"][0]
    assert f"mode {top['mode']}" in first
    assert top["kind"] in first
    assert top["mode"] == 0
    assert top["kind"] == "frequency"
    dashboard.screenshot("alarm-stats")
    assert dashboard.errors == []
    # the e2e server is shared by every module: leave it as found (no model, no session)
    assert server.http.delete(f"/api/sessions/{sid}").status_code == 204
    assert server.http.delete(f"/api/models/{model}").status_code == 204
