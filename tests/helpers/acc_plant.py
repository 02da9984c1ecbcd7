"""Plants read by LVDTs and by accelerometers, and their models, for the agreement tests.

- :func:`two_mode_document` / :func:`two_mode_signals`: two modes read as ``C q`` (LVDTs)
  and ``C q''`` (accelerometers), cheap to observe (the e2e and session tests);
- :func:`truth_document`: the simulator's plant as an LVDT or an accelerometer model.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg
from scipy.linalg import expm, solve_discrete_are

from observer import modal_form
from recordings.sim import Plant

FS = 50.0
FREQS_HZ = (0.5, 1.3)
DAMPING = (0.02, 0.03)
C_Q = np.array([[1.0, 0.3], [0.2, 1.0], [0.1, 0.2]])  # readouts x, z, ty of the two modes
FORCE_RMS = 1e-3  # the ambient force on each mode, per sample
LVDT_NOISE = 1e-6
ACC_NOISE = 1e-5


def _two_mode_plant() -> dict[str, Any]:
    """Continuous modes ``q'' = -w^2 q - 2 zeta w q' + u + w_k``, held at 50 Hz."""
    n = 2 * len(FREQS_HZ)
    Ac = np.zeros((n, n))
    for i, (f, z) in enumerate(zip(FREQS_HZ, DAMPING, strict=True)):
        w = 2 * np.pi * f
        Ac[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = [[0.0, 1.0], [-(w**2), -2 * z * w]]
    Bc = np.zeros((n, 1 + len(FREQS_HZ)))  # the drive on both modes, a force on each
    Bc[1::2, 0] = 1.0
    for i in range(len(FREQS_HZ)):
        Bc[2 * i + 1, 1 + i] = 1.0
    M = expm(np.block([[Ac, Bc], [np.zeros((Bc.shape[1], n + Bc.shape[1]))]]) / FS)
    C_pos = np.zeros((3, n))
    C_pos[:, 0::2] = C_Q
    C_acc = C_Q @ Ac[1::2]  # the modes' accelerations
    D_acc = C_Q @ Bc[1::2]
    return {"A": M[:n, :n], "B": M[:n, n:], "C_lvdt": C_pos, "C_acc": C_acc, "D_acc": D_acc}


def two_mode_document(sensor: str) -> dict[str, Any]:
    p = _two_mode_plant()
    A, B = p["A"], p["B"]
    G = B[:, 1:]
    Q = FORCE_RMS**2 * G @ G.T + 1e-12 * np.eye(A.shape[0])
    if sensor == "lvdt":
        C, D, R = p["C_lvdt"], np.zeros((3, 1)), LVDT_NOISE**2 * np.eye(3)
        names = ["xLvdt", "zLvdt", "tyLvdt"]
    else:
        Dw = p["D_acc"][:, 1:]
        C, D = p["C_acc"], p["D_acc"][:, :1]
        R = ACC_NOISE**2 * np.eye(3) + FORCE_RMS**2 * Dw @ Dw.T
        names = ["xAcc", "zAcc", "tyAcc"]
    scale = float(np.mean(np.diag(R)))
    P = solve_discrete_are(A.T, C.T, Q / scale, R / scale)
    S = C @ P @ C.T + R / scale
    K = A @ P @ C.T @ np.linalg.inv(S)
    S *= scale
    return {
        "format": "modescope.model/1",
        "name": f"e2e agreement {sensor} model",
        "suspension": "WE",
        "sample_rate_hz": FS,
        "inputs": ["xCorr"],
        "outputs": names,
        "A": A.tolist(),
        "B": B[:, :1].tolist(),
        "C": C.tolist(),
        "D": D.tolist(),
        "K": K.tolist(),
        "noise_covariance": ((S + S.T) / 2).tolist(),
    }


def two_mode_signals(duration_s: float, acc_gain: float = 1.0, seed: int = 7) -> dict[str, Any]:
    """The plant's signals: a small drive on xCorr, ambient forces, both kinds of readout.

    ``acc_gain`` multiplies the accelerometers (1.3: their calibration 30 % off).
    """
    p = _two_mode_plant()
    n = round(duration_s * FS)
    rng = np.random.default_rng(seed)
    drive = np.vstack([0.01 * rng.standard_normal(n), FORCE_RMS * rng.standard_normal((2, n))])
    x = np.zeros(p["A"].shape[0])
    X = np.empty((x.size, n))
    for k in range(n):
        X[:, k] = x
        x = p["A"] @ x + p["B"] @ drive[:, k]
    lvdt = p["C_lvdt"] @ X + LVDT_NOISE * rng.standard_normal((3, n))
    acc = p["C_acc"] @ X + p["D_acc"] @ drive + ACC_NOISE * rng.standard_normal((3, n))
    acc *= acc_gain
    zeros = np.zeros(n)
    sig: dict[str, Any] = {"xCorr": drive[0], "zCorr": zeros, "tyCorr": zeros}
    sig |= dict(zip(("xLvdt", "zLvdt", "tyLvdt"), lvdt, strict=True))
    sig |= dict(zip(("xAcc", "zAcc", "tyAcc"), acc, strict=True))
    return sig


def truth_document(plant: Plant, sensor: str, n_modes: int | None = None) -> dict[str, Any]:
    """A CONTRACT-section-2 document of the plant's ``"lvdt"`` or ``"acc"`` outputs.

    ``n_modes`` keeps only the lowest modes (the IP's three: a small observer whose
    tracking is cheap; the chain's response is then part of the noise).

    The Kalman gain comes from the Riccati equation with the ground motion as process
    noise (its per-sample variance through ``G_d``) and, as measurement noise, each
    readout's own noise plus the ground it sees directly (the LVDTs read ring minus
    ground; the accelerometers' white floor and 1/f part, per sample).
    """
    ss = plant.state_space() if sensor == "lvdt" else plant.accelerometer_state_space()
    pr = plant.params
    ground = np.array([pr.ground_microseism_m, pr.ground_microseism_m, pr.ground_yaw_rad]) ** 2
    A, B, C, D, G = ss.A, ss.B, ss.C, ss.D, plant.G_d
    if n_modes is not None:
        modal = modal_form(ss)
        keep = [i for m in modal.modes[:n_modes] for i in m.states]
        Tinv = np.linalg.inv(modal.T)
        A = modal.model.A[np.ix_(keep, keep)]
        B = modal.model.B[keep]
        C = modal.model.C[:, keep]
        G = (Tinv @ G)[keep]
    n = A.shape[0]
    Q = G @ np.diag(ground) @ G.T
    if sensor == "lvdt":
        R = np.diag(plant.lvdt_noise**2) + plant.S_g @ np.diag(ground) @ plant.S_g.T
    else:
        fs = plant.sample_rate_hz
        fc = pr.acc_noise_corner_hz
        per_sample = plant.acc_noise_asd**2 * (fs / 2 + fc**2 / 1e-3)
        R = np.diag(per_sample) + plant.G_acc @ np.diag(ground) @ plant.G_acc.T
    # the gain is unchanged by one scale on Q and R: solve it with R of order one
    scale = float(np.mean(np.diag(R)))
    Q, R = Q / scale, R / scale
    Q += 1e-9 * float(np.max(np.diag(Q))) * np.eye(n)
    P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
    S = (C @ P @ C.T + R) * scale
    K = A @ P @ C.T @ np.linalg.inv(S / scale)
    return {
        "format": "modescope.model/1",
        "name": f"WE truth, {sensor}",
        "suspension": "WE",
        "sample_rate_hz": plant.sample_rate_hz,
        "inputs": list(ss.input_names),
        "outputs": list(ss.output_names),
        "A": A.tolist(),
        "B": B.tolist(),
        "C": C.tolist(),
        "D": D.tolist(),
        "K": K.tolist(),
        "noise_covariance": ((S + S.T) / 2).tolist(),
    }
