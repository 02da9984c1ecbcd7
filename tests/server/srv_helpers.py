"""Test data for the server tests: a small stable observable plant, its document, data."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

FS_HZ = 10.0
MODES_HZ = ((0.5, 0.02), (1.3, 0.01))


def small_plant(
    modes: tuple[tuple[float, float], ...] = MODES_HZ, fs_hz: float = FS_HZ
) -> dict[str, Any]:
    """Two lightly damped modes, 1 input, 2 outputs; ZOH to ``fs_hz``; returns A, B, C, D."""
    blocks = []
    for f, z in modes:
        w = 2 * np.pi * f
        blocks.append(np.array([[0.0, 1.0], [-(w**2), -2 * z * w]]))
    Ac = scipy.linalg.block_diag(*blocks)
    n = Ac.shape[0]
    Bc = np.zeros((n, 1))
    Bc[1::2, 0] = 1.0
    C = np.zeros((2, n))
    C[0, 0::2] = [1.0, 0.6]
    C[1, 0::2] = [0.3, 1.0]
    M = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((1, n + 1))]]) / fs_hz)
    return {"A": M[:n, :n], "B": M[:n, n:], "C": C, "D": np.zeros((2, 1))}


def model_document(**over: Any) -> dict[str, Any]:
    """A CONTRACT-section-2 document of :func:`small_plant` with a DARE gain."""
    p = small_plant()
    n = p["A"].shape[0]
    Q = 1e-3 * np.eye(n)
    R = 1e-2 * np.eye(2)
    P = scipy.linalg.solve_discrete_are(p["A"].T, p["C"].T, Q, R)
    S = p["C"] @ P @ p["C"].T + R
    K = p["A"] @ P @ p["C"].T @ np.linalg.inv(S)
    doc = {
        "format": "modescope.model/1",
        "name": "test plant",
        "suspension": "WE",
        "sample_rate_hz": FS_HZ,
        "inputs": ["xCorr"],
        "outputs": ["xLvdt", "zLvdt"],
        "A": p["A"].tolist(),
        "B": p["B"].tolist(),
        "C": p["C"].tolist(),
        "D": p["D"].tolist(),
        "K": K.tolist(),
        "noise_covariance": ((S + S.T) / 2).tolist(),
    }
    doc.update(over)
    return doc


def simulate_plant(duration_s: float, *, seed: int, fs_hz: float = FS_HZ) -> dict[str, np.ndarray]:
    """Noise-driven response of :func:`small_plant`: signals xCorr, xLvdt, zLvdt."""
    rng = np.random.default_rng(seed)
    p = small_plant(fs_hz=fs_hz)
    N = int(duration_s * fs_hz)
    u = rng.standard_normal(N)
    w = rng.standard_normal((p["A"].shape[0], N)) * 0.05
    x = np.zeros(p["A"].shape[0])
    Y = np.empty((2, N))
    for k in range(N):
        Y[:, k] = p["C"] @ x
        x = p["A"] @ x + p["B"][:, 0] * u[k] + w[:, k]
    Y += 0.01 * rng.standard_normal(Y.shape)
    return {"xCorr": u, "xLvdt": Y[0], "zLvdt": Y[1]}


def run_async(fn: Any) -> Any:
    """Run ``asyncio.run(fn())`` in a fresh thread (another test may leave a loop running)."""
    import asyncio
    import threading

    out: dict[str, Any] = {}

    def target() -> None:
        try:
            out["value"] = asyncio.run(fn())
        except BaseException as exc:  # re-raised in the caller's thread
            out["error"] = exc

    th = threading.Thread(target=target)
    th.start()
    th.join()
    if "error" in out:
        raise out["error"]
    return out.get("value")


def three_mode_document(weak: float, freqs_hz: tuple[float, float, float]) -> dict[str, Any]:
    """Three lightly damped modes, the middle one driven ``weak`` times as hard, 2 LVDTs."""
    fs = 10.0
    blocks, bs = [], []
    for f, gain in zip(freqs_hz, (1.0, weak, 1.0), strict=True):
        w = 2 * np.pi * f
        blocks.append(np.array([[0.0, 1.0], [-(w**2), -2 * 0.01 * w]]))
        bs.append([0.0, gain])
    Ac = scipy.linalg.block_diag(*blocks)
    Bc = np.array(bs, dtype=float).reshape(-1, 1)
    n = Ac.shape[0]
    E = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((1, n + 1))]]) / fs)
    A, B = E[:n, :n], E[:n, n:]
    C = np.zeros((2, n))
    C[0, 0::2] = [1.0, 0.7, 0.4]
    C[1, 0::2] = [0.3, 1.0, 0.8]
    Q, R = 1e-3 * np.eye(n), 1e-2 * np.eye(2)
    P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
    S = C @ P @ C.T + R
    K = A @ P @ C.T @ np.linalg.inv(S)
    return model_document(
        A=A.tolist(),
        B=B.tolist(),
        C=C.tolist(),
        D=np.zeros((2, 1)).tolist(),
        K=K.tolist(),
        noise_covariance=((S + S.T) / 2).tolist(),
    )


def simulate_document(doc: dict[str, Any], duration_s: float, seed: int) -> dict[str, np.ndarray]:
    """A model document's response to a white drive plus process and LVDT noise."""
    rng = np.random.default_rng(seed)
    N = int(duration_s * doc["sample_rate_hz"])
    A, B, C = (np.array(doc[k]) for k in ("A", "B", "C"))
    u = rng.standard_normal(N)
    x, Y = np.zeros(A.shape[0]), np.empty((C.shape[0], N))
    for k in range(N):
        Y[:, k] = C @ x
        x = A @ x + B[:, 0] * u[k] + 0.02 * rng.standard_normal(A.shape[0])
    Y += 0.01 * rng.standard_normal(Y.shape)
    return {"xCorr": u, "xLvdt": Y[0], "zLvdt": Y[1]}
