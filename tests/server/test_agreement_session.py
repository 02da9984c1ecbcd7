"""A session running an LVDT model and an accelerometer model of one plant (the real path).

The two-mode plant of :mod:`acc_plant` read by both kinds of sensor: calibrated, the two
observers agree on every mode and no sensor alarm is raised; with the accelerometers
30 % off, each mode's amplitudes disagree and a MINOR ``sensor_disagreement`` alarm fires
per mode, naming both models, while no frequency or damping (mode) alarm is raised.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from acc_plant import FS, two_mode_document, two_mode_signals
from fastapi.testclient import TestClient
from threadpoolctl import threadpool_limits

from server.app import create_app
from server.services.clock import FakeClock
from server.settings import Settings

pytestmark = pytest.mark.slow


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    s = Settings(
        data_dir=tmp_path / "data",
        demo=False,
        worker="thread",
        tracking_window_s=120.0,
        tracking_step_s=10.0,
        reference_period_s=0.0,
    )
    # one BLAS thread: on the shared two cores the whittle fits' threaded BLAS spends most
    # of its time contending (a 300 s replay 143 s against 10 s single-threaded)
    with (
        threadpool_limits(limits=1, user_api="blas"),
        TestClient(create_app(s, clock=FakeClock())) as c,
    ):
        yield c


def _session(c: TestClient, acc_gain: float) -> tuple[str, dict[str, str], list[dict[str, Any]]]:
    hub = c.app.state.hub  # type: ignore[attr-defined]
    rec = hub.recordings.add_arrays(
        suspension="WE", sample_rate_hz=FS, data=two_mode_signals(900.0, acc_gain), name="acc"
    )
    ids = {
        s: c.post("/api/models", json=two_mode_document(s)).json()["id"] for s in ("lvdt", "acc")
    }
    body = {"recording": rec["id"], "models": [ids["lvdt"], ids["acc"]], "speed": 0}
    sid = c.post("/api/sessions", json=body).json()["id"]
    t0 = time.monotonic()
    while c.get(f"/api/sessions/{sid}").json()["state"] != "finished":
        assert time.monotonic() - t0 < 240, "the replay did not finish"
        time.sleep(0.1)
    frames = []
    with c.websocket_connect(f"/ws/sessions/{sid}") as ws:  # the greeting: latest frames
        for _ in range(50):
            m = json.loads(ws.receive_text())
            if m["type"] == "agreement":
                frames.append(m)
                break
    return sid, ids, frames


def test_calibrated_sensors_agree_and_raise_no_sensor_alarm(client: TestClient) -> None:
    sid, ids, frames = _session(client, 1.0)
    (fr,) = frames
    assert (fr["lvdt_model"], fr["acc_model"]) == (ids["lvdt"], ids["acc"])
    assert [(e["lvdt_mode"], e["acc_mode"]) for e in fr["modes"]] == [(0, 0), (1, 1)]
    for e in fr["modes"]:
        assert e["state"] == "agree", e
        assert e["amplitude_ratio"] == pytest.approx(1.0, abs=0.1)
        assert e["amplitude_sigmas"] < 3
        assert e["frequency_sigmas"] < 3
    alarms = client.get(f"/api/sessions/{sid}/alarms").json()
    assert not [a for a in alarms if a["kind"] == "sensor_disagreement"]


def test_an_accelerometer_off_by_30_percent_is_a_sensor_alarm_not_a_mode_alarm(
    client: TestClient,
) -> None:
    sid, ids, frames = _session(client, 1.3)
    (fr,) = frames
    for e in fr["modes"]:
        assert e["state"] == "disagree", e
        assert e["worst"] == "amplitude"
        assert e["amplitude_ratio"] == pytest.approx(1.3, abs=0.13)
        assert e["frequency_sigmas"] < 3  # a gain changes no frequency
    alarms = client.get(f"/api/sessions/{sid}/alarms").json()
    sensor = [a for a in alarms if a["kind"] == "sensor_disagreement"]
    assert sorted(a["mode"] for a in sensor) == [0, 1]
    for a in sensor:
        assert a["state"] == "firing"
        assert a["severity"] == "MINOR"
        assert a["model"] == f"{ids['lvdt']}+{ids['acc']}"
        assert ids["lvdt"] in a["message"]
        assert ids["acc"] in a["message"]
    assert not [a for a in alarms if a["kind"] in ("frequency", "damping")]
