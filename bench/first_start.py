"""Time a first start: ``modescope serve`` on an empty data dir until live trends and an alarm.

Run by hand: ``.venv/bin/python bench/first_start.py``. It starts a real server (uvicorn,
process workers) on a fresh temporary data dir, polls ``/api/health`` until the demo
session exists, joins ``WS /ws/sessions/demo`` and prints the wall-clock seconds from the
server's start to: each phase of the demo build (``demo.state``), the demo running, the
first ``modes`` frame, and the first alarm frame in state ``firing``. ``--hog`` runs a
busy loop beside it (a loaded machine).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import websockets


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def watch(base: str, t0: float, timeout_s: float) -> dict[str, float]:
    out: dict[str, float] = {}
    async with httpx.AsyncClient(base_url=base, timeout=5.0) as c:
        while time.monotonic() - t0 < timeout_s:
            try:
                h = (await c.get("/api/health")).json()
                phase = f"  {h.get('demo', {}).get('state')}"
                if phase not in out:
                    out[phase] = time.monotonic() - t0  # when each build phase began
                if h.get("demo", {}).get("state") == "running":
                    out["demo running"] = time.monotonic() - t0
                    break
                if h.get("demo", {}).get("state") == "failed":
                    raise RuntimeError(f"the demo failed: {h['demo']}")
            except httpx.TransportError:
                pass
            await asyncio.sleep(0.25)
    ws_url = base.replace("http", "ws") + "/ws/sessions/demo"
    async with websockets.connect(ws_url, max_size=None) as ws:
        while time.monotonic() - t0 < timeout_s and "first firing alarm" not in out:
            msg = json.loads(await asyncio.wait_for(ws.recv(), timeout_s))
            if msg.get("type") == "modes" and "first modes frame" not in out:
                out["first modes frame"] = time.monotonic() - t0
            a = msg.get("alarm") or {}
            if msg.get("type") == "alarm" and a.get("state") == "firing":
                out["first firing alarm"] = time.monotonic() - t0
                out["  its session time s"] = float(msg.get("t", float("nan")))
                print(f"  alarm: {a.get('message')}")
    # the demo's other suspensions are built after the first one runs: until they run too
    async with httpx.AsyncClient(base_url=base, timeout=5.0) as c:
        while time.monotonic() - t0 < timeout_s:
            try:
                h = (await c.get("/api/health")).json()
            except httpx.TransportError:  # a busy server: ask again
                await asyncio.sleep(0.5)
                continue
            members = h.get("demo", {}).get("members", {})
            for name, phase in members.items():
                key = f"{name} {phase}"
                if key not in out and (phase == "running" or phase.startswith("failed")):
                    out[key] = time.monotonic() - t0
            if all(p == "running" or p.startswith("failed") for p in members.values()):
                break
            await asyncio.sleep(0.5)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--timeout-s", type=float, default=300.0)
    ap.add_argument(
        "--hog",
        action="store_true",
        help="run a CPU hog (python -c 'while 1: pass') beside the server, as a loaded machine",
    )
    args = ap.parse_args()
    root = Path(__file__).resolve().parents[1]
    exe = root / ".venv" / "bin" / "modescope"
    with tempfile.TemporaryDirectory() as d:
        port = _port()
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        hog = subprocess.Popen([sys.executable, "-c", "while 1: pass"]) if args.hog else None
        t0 = time.monotonic()
        proc = subprocess.Popen(
            [str(exe), "serve", "--port", str(port), "--data-dir", d],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            res = asyncio.run(watch(f"http://127.0.0.1:{port}", t0, args.timeout_s))
        finally:
            proc.terminate()
            proc.wait(10)
            if hog is not None:
                hog.kill()
                hog.wait(10)
    for k, v in res.items():
        print(f"{k:>50}: {v:7.1f}")
    return 0 if "first firing alarm" in res else 1


if __name__ == "__main__":
    sys.exit(main())
