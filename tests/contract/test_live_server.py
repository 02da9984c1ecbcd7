"""Every endpoint of CONTRACT sections 2-5 against a real uvicorn, with the websockets client."""

from __future__ import annotations

import io
import json
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from live_server import LiveServer
from srv_helpers import model_document, simulate_plant
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from recordings import RecordingWriter
from server.messages import message_adapter


def _mcap(path: Path, duration_s: float, seed: int) -> bytes:
    d = simulate_plant(duration_s, seed=seed)
    n = d["xCorr"].size
    rng = np.random.default_rng(seed)
    with RecordingWriter(path, suspension="WE", sample_rate_hz=10.0) as w:
        for k in range(0, n, 500):
            sl = slice(k, min(n, k + 500))
            m = sl.stop - sl.start
            w.write_block(
                1_700_000_000_000_000_000 + k * 100_000_000,
                {
                    "xCorr": d["xCorr"][sl],
                    "zCorr": np.zeros(m),
                    "tyCorr": np.zeros(m),
                    "xLvdt": d["xLvdt"][sl],
                    "zLvdt": d["zLvdt"][sl],
                    "tyLvdt": 0.01 * rng.standard_normal(m),
                },
            )
    return path.read_bytes()


@pytest.fixture(scope="module")
def mcap_bytes(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    return _mcap(tmp_path_factory.mktemp("rec") / "t.mcap", 400.0, 3)


def _wait(c: httpx.Client, url: str, key: str, values: set[str], timeout_s: float = 60) -> Any:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        body = c.get(url).json()
        if body[key] in values:
            return body
        time.sleep(0.05)
    raise AssertionError(f"{url} never reached {values}: {body}")


def test_health_and_access(live: LiveServer) -> None:
    with httpx.Client(base_url=live.base) as c:
        r = c.get("/api/health")
        assert r.status_code == 200
        assert r.json()["status"] == "ok"
        r = c.post("/api/models", json=model_document())
        assert r.status_code == 401
        assert "Bearer" in r.json()["detail"]
        assert c.delete("/api/models/abc").status_code == 401
        assert c.post("/api/sessions", json={"recording": "x"}).status_code == 401
        assert c.get("/openapi.json").status_code == 200
    with connect(f"{live.ws}/ws/ingest/WE") as ws:
        with pytest.raises(ConnectionClosed) as info:
            ws.recv(timeout=5)
        assert info.value.rcvd is not None
        assert info.value.rcvd.code == 4401
        assert "Bearer" in info.value.rcvd.reason


def test_models_endpoints(live: LiveServer) -> None:
    with httpx.Client(base_url=live.base, headers=live.auth) as c:
        r = c.post("/api/models", json=model_document())
        assert r.status_code == 201
        s = r.json()
        assert {"id", "order", "modes", "hankel_singular_values", "observable"} <= set(s)
        assert s["modes"][0].keys() >= {"index", "frequency_hz", "damping_ratio"}
        buf = io.BytesIO()
        np.savez(
            buf,
            **{
                k: np.asarray(v)
                for k, v in model_document().items()
                if k not in ("inputs", "outputs", "format", "name", "suspension")
            },
        )
        r = c.post("/api/models", files={"file": ("m.npz", buf.getvalue())})
        assert r.status_code == 201, r.text
        assert len(c.get("/api/models").json()) == 2
        got = c.get(f"/api/models/{s['id']}").json()
        assert got["summary"]["id"] == s["id"]
        assert got["document"]["format"] == "modescope.model/1"
        assert c.delete(f"/api/models/{s['id']}").status_code == 204
        assert c.get(f"/api/models/{s['id']}").status_code == 404
        assert c.delete(f"/api/models/{s['id']}").status_code == 404


def test_recordings_endpoints_and_bad_files(live: LiveServer, mcap_bytes: bytes) -> None:
    with httpx.Client(base_url=live.base, headers=live.auth) as c:
        r = c.post("/api/recordings", files={"file": ("t.mcap", mcap_bytes)})
        assert r.status_code == 201, r.text
        s = r.json()
        assert s["suspension"] == "WE"
        assert s["sample_rate_hz"] == pytest.approx(10.0)
        assert s["duration_s"] == pytest.approx(400.0, abs=0.2)
        assert {"xCorr", "xLvdt", "zLvdt"} <= set(s["signals"])
        assert s["id"] in [x["id"] for x in c.get("/api/recordings").json()]
        n = len(c.get("/api/recordings").json())
        bad = [
            ("t.mcap", mcap_bytes[: len(mcap_bytes) // 2], 422),  # truncated
            ("t.mcap", np.random.default_rng(0).bytes(5000), 422),  # random bytes
            ("t.mcap", b"", 422),
            ("t.txt", b"hello", 415),
            ("big.mcap", mcap_bytes[:8] + b"\0" * 2_100_000, 413),
        ]
        for name, data, status in bad:
            r = c.post("/api/recordings", files={"file": (name, data)})
            assert r.status_code == status, (name, r.text)
            assert isinstance(r.json()["detail"], str)
            assert "Traceback" not in r.text
        r = c.post("/api/recordings", content=b"x", headers={"content-type": "text/plain"})
        assert r.status_code == 415
        assert len(c.get("/api/recordings").json()) == n
        assert c.get("/api/health").status_code == 200


def test_session_endpoints_and_websocket(live: LiveServer, mcap_bytes: bytes) -> None:
    with httpx.Client(base_url=live.base, headers=live.auth) as c:
        rec = c.post("/api/recordings", files={"file": ("t.mcap", mcap_bytes)}).json()["id"]
        mid = c.post("/api/models", json=model_document()).json()["id"]
        r = c.post("/api/sessions", json={"recording": rec, "models": [mid], "speed": 100})
        assert r.status_code == 201, r.text
        sid = r.json()["id"]
        seen: dict[str, int] = {}
        seqs: list[int] = []
        with connect(f"{live.ws}/ws/sessions/{sid}") as ws:
            t0 = time.monotonic()
            while time.monotonic() - t0 < 30:
                msg = message_adapter.validate_json(ws.recv(timeout=10))
                seen[msg.type] = seen.get(msg.type, 0) + 1
                seqs.append(msg.seq)
                if msg.type == "status" and msg.state == "finished":
                    break
        assert {"status", "modes", "hsv", "bode", "health", "trend"} <= set(seen)
        tail = seqs[len(seqs) - 50 :]
        assert tail == sorted(tail)
        st = c.get(f"/api/sessions/{sid}").json()
        assert st["state"] == "finished"
        assert {"position_s", "duration_s", "speed"} <= set(st)
        st = c.post(
            f"/api/sessions/{sid}/control", json={"action": "seek", "position_s": 10}
        ).json()
        assert st["position_s"] == pytest.approx(10)
        assert (
            c.post(f"/api/sessions/{sid}/control", json={"action": "speed", "speed": 0}).json()[
                "speed"
            ]
            == 0
        )
        assert (
            c.post(f"/api/sessions/{sid}/control", json={"action": "play"}).json()["state"]
            == "playing"
        )
        _wait(c, f"/api/sessions/{sid}", "state", {"finished"})
        alarms = c.get(f"/api/sessions/{sid}/alarms").json()
        assert isinstance(alarms, list)
        for a in alarms:
            assert {
                "id",
                "model",
                "mode",
                "kind",
                "state",
                "severity",
                "since_s",
                "fired_s",
                "value",
                "reference",
                "acknowledged",
            } <= set(a)
        if alarms:
            r = c.post(f"/api/sessions/{sid}/alarms/{alarms[0]['id']}/ack")
            assert r.status_code == 200
            assert r.json()["acknowledged"] is True
        assert c.post(f"/api/sessions/{sid}/alarms/nope/ack").status_code == 404
        tr = c.get(f"/api/sessions/{sid}/trends").json()
        assert f"{mid}/0/frequency_hz" in tr["series"]
        assert c.delete(f"/api/sessions/{sid}").status_code == 204
        assert c.get(f"/api/sessions/{sid}").status_code == 404


def test_ingest_websocket(live: LiveServer) -> None:
    with httpx.Client(base_url=live.base, headers=live.auth) as c:
        c.post("/api/models", json=model_document(suspension="NE"))
    data = simulate_plant(60.0, seed=9)
    with connect(f"{live.ws}/ws/ingest/NE", additional_headers=live.auth) as ws:
        for k in range(0, 600, 50):
            ws.send(
                json.dumps(
                    {
                        "t0": 1.7e9 + k / 10,
                        "sample_rate_hz": 10.0,
                        "signals": {n: v[k : k + 50].tolist() for n, v in data.items()},
                    }
                )
            )
            ack = json.loads(ws.recv(timeout=10))
            assert ack["ok"], ack
        ws.send(json.dumps({"sample_rate_hz": "fast", "signals": {}}))
        assert json.loads(ws.recv(timeout=10))["ok"] is False
    with httpx.Client(base_url=live.base) as c:
        st = c.get("/api/sessions/live-NE").json()
        assert st["kind"] == "live"
        assert st["position_s"] == pytest.approx(60.0)


@pytest.mark.slow
def test_identification_endpoints(live: LiveServer, mcap_bytes: bytes) -> None:
    with httpx.Client(base_url=live.base, headers=live.auth) as c:
        rec = c.post("/api/recordings", files={"file": ("t.mcap", mcap_bytes)}).json()["id"]
        body = {"recordings": [rec], "inputs": ["xCorr"], "outputs": ["xLvdt", "zLvdt"], "order": 4}
        r = c.post("/api/identifications", json=body)
        assert r.status_code == 202, r.text
        job = r.json()
        assert job["state"] in ("queued", "running")
        done = _wait(c, f"/api/identifications/{job['id']}", "state", {"done", "failed"}, 240)
        assert done["state"] == "done", done
        assert done["progress"] == 1.0
        model = c.get(f"/api/models/{done['model']}").json()["summary"]
        freqs = sorted(m["frequency_hz"] for m in model["modes"])
        # 400 s at 10 Hz with process noise on every state: a few per cent is what N4SID gets
        np.testing.assert_allclose(freqs, [0.5, 1.3], rtol=0.05)
        assert c.get("/api/identifications/nope").status_code == 404
        r = c.post("/api/identifications", json={**body, "recordings": ["nope"]})
        assert r.status_code == 404
        r = c.post("/api/identifications", json={**body, "inputs": ["qCorr"]})
        assert r.status_code == 422
        assert "qCorr" in r.json()["detail"]


def test_identification_can_be_cancelled(live: LiveServer, mcap_bytes: bytes) -> None:
    with httpx.Client(base_url=live.base, headers=live.auth) as c:
        rec = c.post("/api/recordings", files={"file": ("t.mcap", mcap_bytes)}).json()["id"]
        job = c.post("/api/identifications", json={"recordings": [rec], "order": 4}).json()
        r = c.delete(f"/api/identifications/{job['id']}")
        assert r.status_code == 200
        assert r.json()["state"] == "cancelled"
        assert c.get(f"/api/identifications/{job['id']}").json()["state"] == "cancelled"
        assert c.delete(f"/api/identifications/{job['id']}").status_code == 409
        assert c.delete("/api/identifications/nope").status_code == 404
        assert c.get("/api/health").status_code == 200
