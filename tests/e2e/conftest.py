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
import numpy as np
import pytest
from playwright.sync_api import sync_playwright
from scipy.linalg import expm, solve_discrete_are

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


class Server:
    """A running modescope server: its base URL, data directory and log."""

    def __init__(self, base_url: str, data_dir: Path, log_path: Path) -> None:
        self.base_url = base_url
        self.data_dir = data_dir
        self.log_path = log_path
        self.http = httpx.Client(base_url=base_url, timeout=60.0)

    def log_tail(self, n: int = 40) -> str:
        lines = self.log_path.read_text(errors="replace").splitlines()
        return "\n".join(lines[-n:])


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


class Page:
    """A dashboard tab with its console errors and its screenshot folder."""

    def __init__(self, page: Any, out_dir: Path) -> None:
        self.page = page
        self.out_dir = out_dir
        self.errors: list[str] = []

    def screenshot(self, name: str) -> Path:
        path = self.out_dir / f"{name}.png"
        self.page.screenshot(path=str(path), full_page=True)
        print(f"screenshot: {path}")
        return path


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


def model_document(
    freqs_hz: tuple[float, ...] = (0.045, 0.9),
    damping: tuple[float, ...] = (0.02, 0.05),
    *,
    name: str = "e2e two-mode model",
    suspension: str = "WE",
    sample_rate_hz: float = 50.0,
) -> dict[str, Any]:
    """A small valid model document (CONTRACT section 2): lightly damped modes, ZOH at 50 Hz.

    The predictor gain and innovation covariance come from the discrete Riccati equation
    (Anderson & Moore 1979, ch. 4), so the document is what an identification would give.
    """
    dt = 1.0 / sample_rate_hz
    blocks = []
    for f, z in zip(freqs_hz, damping, strict=True):
        w = 2 * np.pi * f
        blocks.append(np.array([[0.0, 1.0], [-(w**2), -2 * z * w]]))
    n = 2 * len(blocks)
    Ac = np.zeros((n, n))
    for i, blk in enumerate(blocks):
        Ac[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = blk
    Bc = np.zeros((n, 1))
    Bc[1::2, 0] = 1.0
    # Zero-order hold through the exponential of the augmented matrix.
    M = expm(np.block([[Ac, Bc], [np.zeros((1, n + 1))]]) * dt)
    A, B = M[:n, :n], M[:n, n:]
    rng = np.random.default_rng(5)
    C = rng.normal(size=(3, n))
    D = np.zeros((3, 1))
    Q = 1e-6 * np.eye(n)
    R = 1e-4 * np.eye(3)
    P = solve_discrete_are(A.T, C.T, Q, R)
    S = C @ P @ C.T + R
    K = A @ P @ C.T @ np.linalg.inv(S)
    return {
        "format": "modescope.model/1",
        "name": name,
        "suspension": suspension,
        "sample_rate_hz": sample_rate_hz,
        "inputs": ["xCorr"],
        "outputs": ["xLvdt", "zLvdt", "tyLvdt"],
        "A": A.tolist(),
        "B": B.tolist(),
        "C": C.tolist(),
        "D": D.tolist(),
        "K": K.tolist(),
        "noise_covariance": ((S + S.T) / 2).tolist(),
    }
