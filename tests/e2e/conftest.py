"""A real uvicorn server and a real headless Debian chromium, driven by Playwright.

The server runs as a subprocess (``python -m uvicorn --factory server.app:create_app``) on a
free loopback port with a temporary data directory. Each test gets a fresh page whose console
errors are collected, and a screenshot folder under ``test-results/e2e/<test>/``.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from e2e_support import Page, Server, serve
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


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    data_dir = tmp_path_factory.mktemp("modescope-data")
    # Short tracking windows so a drift shows within a few minutes of session time.
    env = {
        "MODESCOPE_TRACKING_WINDOW_S": "120",
        "MODESCOPE_TRACKING_STEP_S": "10",
        "MODESCOPE_REFERENCE_PERIOD_S": "0",
    }
    with serve(data_dir, data_dir.parent / "uvicorn.log", env) as srv:
        yield srv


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
