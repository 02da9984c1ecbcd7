"""A real uvicorn server and a real headless Debian chromium, driven by Playwright.

The server runs as a subprocess (``python -m uvicorn --factory server.app:create_app``) on a
free loopback port with a temporary data directory. Each test gets a fresh page whose console
errors are collected, and a screenshot folder under ``test-results/e2e/<test>/``.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from e2e_support import Page, Server
from playwright.sync_api import sync_playwright

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "test-results" / "e2e"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    data_dir = tmp_path_factory.mktemp("modescope-data")
    log_path = data_dir.parent / "uvicorn.log"
    port = _free_port()
    env = {
        **os.environ,
        "MODESCOPE_DATA_DIR": str(data_dir),
        "MODESCOPE_DEMO": "false",
        "MODESCOPE_WORKER": "thread",
        # Short tracking windows so a drift shows within a few minutes of session time.
        "MODESCOPE_TRACKING_WINDOW_S": "120",
        "MODESCOPE_TRACKING_STEP_S": "10",
        "MODESCOPE_REFERENCE_PERIOD_S": "0",
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
    }
    env.pop("MODESCOPE_TOKEN", None)
    cmd = [sys.executable, "-m", "uvicorn", "--factory", "server.app:create_app"]
    cmd += ["--host", "127.0.0.1", "--port", str(port), "--log-level", "warning"]
    with log_path.open("wb") as log:
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    base_url = f"http://127.0.0.1:{port}"
    srv = Server(base_url, data_dir, log_path)
    try:
        deadline = time.monotonic() + 60
        while True:
            if proc.poll() is not None:
                pytest.fail(f"uvicorn exited with {proc.returncode}:\n{srv.log_tail()}")
            try:
                if srv.http.get("/api/health").status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"the server did not answer /api/health in 60 s:\n{srv.log_tail()}")
            time.sleep(0.2)
        yield srv
    finally:
        srv.http.close()
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


@pytest.fixture(scope="session")
def browser() -> Iterator[Any]:
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def dashboard(server: Server, browser: Any, request: pytest.FixtureRequest) -> Iterator[Page]:
    out_dir = RESULTS / re.sub(r"[^\w.-]+", "_", request.node.name)
    out_dir.mkdir(parents=True, exist_ok=True)
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    page = context.new_page()
    page.set_default_timeout(30_000)
    tab = Page(page, out_dir)
    page.on("console", lambda m: tab.errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: tab.errors.append(f"uncaught: {e}"))
    page.goto(server.base_url + "/")
    page.wait_for_selector("body[data-ready='1']")
    try:
        yield tab
    finally:
        context.close()
