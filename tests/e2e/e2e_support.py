"""Helpers of the end-to-end tests: a small valid model document, recordings of its plant, the
setup most dashboard modules share (that model with a steady and a drifting recording) and the
session bar's start."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_are

__all__ = [
    "DAMPING",
    "FREQS_HZ",
    "Page",
    "PlantSetup",
    "Server",
    "axe_violations",
    "close_tab",
    "model_document",
    "plant_setup",
    "remove_model",
    "start_session",
    "upload_recording",
    "write_ambient_recording",
]

#: axe-core, the npm package of tests/node (``make node-deps``)
AXE = Path(__file__).resolve().parents[1] / "node" / "node_modules" / "axe-core" / "axe.min.js"

#: the two modes of the shared e2e plant, Hz, and their damping ratios
FREQS_HZ = (0.5, 1.3)
DAMPING = (0.02, 0.03)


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


ROOT = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def serve(data_dir: Path, log_path: Path, env: Mapping[str, str]) -> Iterator[Server]:
    """A real ``uvicorn`` of the app on a free loopback port, until the block ends.

    ``env`` adds to (or overrides) the server's environment: no demo, thread workers and
    one BLAS thread by default, never a token. It fails the test with the server's log
    when uvicorn exits or does not answer ``/api/health`` within 60 s.
    """
    port = _free_port()
    full = {
        **os.environ,
        "MODESCOPE_DATA_DIR": str(data_dir),
        "MODESCOPE_DEMO": "false",
        "MODESCOPE_WORKER": "thread",
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        **env,
    }
    full.pop("MODESCOPE_TOKEN", None)
    cmd = [sys.executable, "-m", "uvicorn", "--factory", "server.app:create_app"]
    cmd += ["--host", "127.0.0.1", "--port", str(port), "--log-level", "warning"]
    with log_path.open("wb") as log:
        proc = subprocess.Popen(cmd, cwd=ROOT, env=full, stdout=log, stderr=subprocess.STDOUT)
    srv = Server(f"http://127.0.0.1:{port}", data_dir, log_path)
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


class Page:
    """A dashboard tab with its console errors and its screenshot folder."""

    def __init__(self, page: Any, out_dir: Path) -> None:
        self.page = page
        self.out_dir = out_dir
        self.errors: list[str] = []

    def screenshot(self, name: str) -> Path:
        path = self.out_dir / f"{name}.png"
        # From the top: a full-page shot of a scrolled page draws the sticky bar mid-page.
        self.page.evaluate("window.scrollTo(0, 0)")
        self.page.screenshot(path=str(path), full_page=True)
        print(f"screenshot: {path}")
        return path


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


def write_ambient_recording(
    path: Path,
    *,
    freqs_hz: tuple[float, ...],
    damping: tuple[float, ...],
    duration_s: float,
    drift_from_s: float | None = None,
    drift_rel: float = 0.0,
    drift_modes: tuple[int, ...] = (0,),
    excitation_rms: float = 0.0,
    seed: int = 1,
) -> Path:
    """Write an ambient (no excitation) MCAP recording of the e2e plant.

    The plant is :func:`model_document`'s, driven by its innovation noise; from
    ``drift_from_s`` on, the frequency of each mode of ``drift_modes`` (the first by default)
    is ``(1 + drift_rel)`` times the reference (a step drift, as a warming inverted pendulum
    shifts its resonance). With
    ``excitation_rms`` > 0, white noise drives ``xCorr`` (an open-loop experiment).
    """
    from recordings import RecordingWriter

    fs = 50.0
    n = round(duration_s * fs)
    ref = model_document(freqs_hz, damping)
    moved = tuple(f * (1 + drift_rel) if i in drift_modes else f for i, f in enumerate(freqs_hz))
    drifted = model_document(moved, damping)
    k_drift = n if drift_from_s is None else round(drift_from_s * fs)
    rng = np.random.default_rng(seed)
    S = np.array(ref["noise_covariance"])
    e = rng.multivariate_normal(np.zeros(3), S, size=n).T
    u = excitation_rms * rng.normal(size=n)
    y = np.zeros((3, n))
    x = np.zeros(len(ref["A"]))
    for doc, k0, k1 in ((ref, 0, k_drift), (drifted, k_drift, n)):
        A, B, C, K = (np.array(doc[k]) for k in ("A", "B", "C", "K"))
        b = B[:, 0]
        for k in range(k0, k1):
            y[:, k] = C @ x + e[:, k]
            x = A @ x + b * u[k] + K @ e[:, k]
    zeros = np.zeros(n)
    meta = {
        "excitation": "xCorr" if excitation_rms > 0 else "none",
        "description": "e2e plant"
        + (f", step drift of modes {list(drift_modes)}" if drift_from_s else ""),
    }
    with RecordingWriter(path, suspension="WE", sample_rate_hz=fs, metadata=meta) as w:
        w.write_block(
            1_700_000_000_000_000_000,
            {"xCorr": u, "zCorr": zeros, "tyCorr": zeros}
            | {"xLvdt": y[0], "zLvdt": y[1], "tyLvdt": y[2]},
        )
    return path


def upload_recording(server: Server, path: Path) -> str:
    """Upload an MCAP file (``POST /api/recordings``); return its id."""
    with path.open("rb") as f:
        r = server.http.post(
            "/api/recordings", files={"file": (path.name, f, "application/octet-stream")}
        )
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


@dataclass(frozen=True)
class PlantSetup:
    """The shared e2e plant on the server: its model and two 900 s recordings of it."""

    model: str
    steady: str  # at the reference
    drift: str  # mode 0 steps up by 8 % at 150 s


def _stem(name: str) -> str:
    return "-".join(name.split())


def plant_setup(
    server: Server, directory: Path, name: str, *, steady_s: float = 900.0
) -> Iterator[PlantSetup]:
    """Upload the model of :data:`FREQS_HZ` and its steady and drifting recordings; yield them.

    The body of a module-scoped fixture (``yield from plant_setup(...)``). Every e2e module
    shares one server, so afterwards the sessions that ran the model and the model itself are
    deleted (recordings have no DELETE; their names carry ``name``). The steady recording
    lasts ``steady_s``.
    """
    r = server.http.post("/api/models", json=model_document(FREQS_HZ, DAMPING, name=name))
    assert r.status_code == 201, r.text
    model = str(r.json()["id"])
    steady = write_ambient_recording(
        directory / f"{_stem(name)}-steady.mcap",
        freqs_hz=FREQS_HZ,
        damping=DAMPING,
        duration_s=steady_s,
    )
    drift = write_ambient_recording(
        directory / f"{_stem(name)}-drift.mcap",
        freqs_hz=FREQS_HZ,
        damping=DAMPING,
        # 900 s: the CUSUM calibrated to 1 false alarm per mode per 30 days needs more of the
        # drifted data than 450 s to fire
        duration_s=900.0,
        drift_from_s=150.0,
        drift_rel=0.08,
        seed=2,
    )
    yield PlantSetup(model, upload_recording(server, steady), upload_recording(server, drift))
    remove_model(server, model)


def remove_model(server: Server, model: str) -> None:
    """Delete every session that runs ``model``, then the model (the e2e server is shared)."""
    for s in server.http.get("/api/sessions").json():
        if model in s["models"]:
            assert server.http.delete(f"/api/sessions/{s['id']}").status_code in (204, 404)
    assert server.http.delete(f"/api/models/{model}").status_code == 204


def start_session(page: Any, models: list[str] | str, recording: str, speed: str) -> str:
    """Start a session from the session bar with only ``models`` ticked; return its id."""
    chosen = {models} if isinstance(models, str) else set(models)
    page.wait_for_selector(
        f"[data-testid=source-select] option[value='{recording}']", state="attached"
    )
    page.select_option("[data-testid=source-select]", recording)
    page.select_option("[data-testid=speed-select]", speed)
    for m in chosen:
        page.locator(f"[data-testid=model-list] tr[data-model='{m}']").wait_for()
    for box in page.locator("[data-testid=model-list] tr[data-model] input[type=checkbox]").all():
        model = box.locator("xpath=ancestor::tr").get_attribute("data-model")
        box.set_checked(model in chosen)
    page.click("[data-testid=start]")
    page.wait_for_selector("[data-testid=connection]:text('connected')")
    return str(page.evaluate("() => window.modescope.sessionId()"))


def close_tab(tab: Page) -> None:
    """Leave a dashboard tab as a test found it: its alarm dialog closed, its session stopped."""
    if tab.page.locator("#alarm-dialog[open]").count():
        tab.page.keyboard.press("Escape")
    if tab.page.is_enabled("[data-testid=stop]"):
        tab.page.click("[data-testid=stop]")


def axe_violations(page: Any) -> list[dict[str, Any]]:
    """axe-core's serious and critical violations on the page as it is now (injected with
    Playwright's ``add_script_tag``): their rule, impact and first five elements with why."""
    if not AXE.is_file():
        pytest.fail("tests/node/node_modules/axe-core is missing: run `make node-deps`")
    page.add_script_tag(path=str(AXE))
    result = page.evaluate("async () => await axe.run(document, { resultTypes: ['violations'] })")
    return [
        {
            "id": v["id"],
            "impact": v["impact"],
            "nodes": [(n["target"], n.get("failureSummary", "")) for n in v["nodes"]][:5],
        }
        for v in result["violations"]
        if v["impact"] in ("serious", "critical")
    ]
