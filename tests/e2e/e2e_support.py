"""Helpers of the end-to-end tests: a small valid model document and recordings of its plant."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import httpx
import numpy as np
from scipy.linalg import expm, solve_discrete_are

__all__ = ["Page", "Server", "model_document", "upload_recording", "write_ambient_recording"]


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
    excitation_rms: float = 0.0,
    seed: int = 1,
) -> Path:
    """Write an ambient (no excitation) MCAP recording of the e2e plant.

    The plant is :func:`model_document`'s, driven by its innovation noise; from
    ``drift_from_s`` on, the first mode's frequency is ``(1 + drift_rel)`` times the
    reference (a step drift, as a warming inverted pendulum shifts its resonance). With
    ``excitation_rms`` > 0, white noise drives ``xCorr`` (an open-loop experiment).
    """
    from recordings import RecordingWriter

    fs = 50.0
    n = round(duration_s * fs)
    ref = model_document(freqs_hz, damping)
    drifted = model_document((freqs_hz[0] * (1 + drift_rel), *freqs_hz[1:]), damping)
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
        "description": "e2e plant" + (", step drift of mode 0" if drift_from_s else ""),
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
