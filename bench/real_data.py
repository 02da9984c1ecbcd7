"""Identification on real measured structures (DaISy): ours against the Python anchors, one run.

Data and protocol: ``../shared/data/daisy/README.md`` (relative to the repository; give
``--data`` otherwise). Both records are detrended (linear, every column, as the SLICOT
demos do); the model is estimated on the first 2/3 of the flexible structure (robot arm:
the first half) and the whole record is simulated from rest, then scored on the rest:

- simulation fit ``100 (1 - |y - y_sim| / |y - mean y|)`` from the inputs alone,
- one-step prediction fit with the model's K (nfoursid: K from its Q, R, S by the DARE),
- for ours also the fit on the estimation part, to check that the ``fit_percent`` the
  result reports describes the returned model (the issue's floor: not more than 1 point
  above what the model achieves).

Hold-out: the CD player arm (DaISy 96-006, 2 inputs, 2 outputs, 2048 samples; SLICOT's
``cmp_ident.m`` protocol: order 8, 15 block rows; first half to estimate) was never used to
tune ``n4sid``. It is not in the shared data: copy ``CD_player_arm_dat.mat`` from the
SLICOT/SLICOT-SystemIdentification repository (BSD-3) into ``--holdout`` (default
``bench/results/daisy-holdout``). ``--code DIR`` measures another checkout's observer as
"ours" (e.g. the previous release, for before/after figures in one run).

Each method runs in its own subprocess (ours in this interpreter's environment, the
anchors in ``bench/.anchors``, created by ``bench/identify.py``) so that its time and
peak RSS are its own. Methods: ours at the demo order and with ``order=None``, sippy
N4SID, MOESP, CVA, PARSIM-K (``SS_f`` = the demo's block rows, 21 and 20) and nfoursid.
PARSIM-K takes about two minutes on the flexible structure: ``--skip sippy-PARSIM-K``.

Usage: ``.venv/bin/python bench/real_data.py [--data DIR] [--holdout DIR] [--code DIR]
[--records 'robot arm,CD player arm'] [--skip a,b] [--only ours] [--scan 16,24,32,40]`` (``--scan``: ours at more fixed orders, for order=None's check).
Threads: OPENBLAS/OMP set to 1 for every process (``--threads 0`` leaves them).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ANCHOR_PY = ROOT / "bench" / ".anchors" / "bin" / "python"
# record -> (file/array name, input columns, estimation fraction, dt_s, demo order, rows)
RECORDS: dict[str, tuple[str, int, float, float, int, int]] = {
    "flexible structure": ("flexible_structure_dat", 2, 2 / 3, 1 / 1024, 20, 21),
    "robot arm": ("robot_arm_dat", 1, 0.5, 1.0, 4, 20),
    # hold-out: never used to tune n4sid (SLICOT's cmp_ident.m: order 8, 15 block rows)
    "CD player arm (hold-out)": ("CD_player_arm_dat", 2, 0.5, 1.0, 8, 15),
}
HOLDOUT = {"CD player arm (hold-out)"}
METHODS = ["ours", "ours rank one", "ours order=None", "sippy-N4SID", "sippy-MOESP"]
METHODS += ["sippy-CVA"]
METHODS += ["sippy-PARSIM-K", "nfoursid"]


def record_path(data: Path, holdout: Path, record: str) -> Path:
    return (holdout if record in HOLDOUT else data) / f"{RECORDS[record][0]}.mat"


def load(data: Path, holdout: Path, record: str) -> tuple[np.ndarray, np.ndarray, int]:
    import scipy.io as sio
    import scipy.signal as sig

    name, m, frac, _, _, _ = RECORDS[record]
    d = np.asarray(sio.loadmat(str(record_path(data, holdout, record)))[name], dtype=np.float64)
    d = sig.detrend(d, axis=0)
    return d[:, :m].T.copy(), d[:, m:].T.copy(), int(frac * d.shape[0])


# --------------------------------------------------------------------------- workers


def worker(args: argparse.Namespace) -> None:
    """Identify one record with one method, print one JSON line (matrices and costs)."""
    record, method = args.record, args.method
    u, y, ne = load(Path(args.data), Path(args.holdout), record)
    _, _, _, dt, order, rows = RECORDS[record]
    ue, ye = u[:, :ne], y[:, :ne]
    extra: dict[str, Any] = {}
    t0 = time.perf_counter()
    if method.startswith("ours"):
        sys.path.insert(0, str(Path(args.code).resolve()))
        from observer import n4sid

        if "order=" in method and "None" not in method:
            order = int(method.split("order=")[1].split()[0])
        ranks = "one" if method.endswith("rank one") else "data"
        res = n4sid(ue, ye, dt_s=dt, order=None if "None" in method else order, residue_ranks=ranks)
        mod = res.model
        A, B, C, D, K = mod.A, mod.B, mod.C, mod.D, mod.K
        extra = {
            "order": res.order,
            "order_reason": res.order_reason,
            "fit_percent": res.fit_percent.tolist(),
            "steps": list(res.steps),
            "warnings": list(res.warnings),
        }
    elif method.startswith("sippy-"):
        from sippy_unipi import system_identification

        kw: dict[str, Any] = {"SS_fixed_order": order, "SS_f": rows, "tsample": dt}
        if method.startswith("sippy-PARSIM"):
            kw["SS_p"] = rows
        mod = system_identification(ye.copy(), ue.copy(), method[6:], **kw)
        A, B, C, D = (np.asarray(getattr(mod, k)) for k in "ABCD")
        K = np.asarray(mod.K) if np.size(mod.K) else None
    else:
        import pandas as pd
        import scipy.linalg as la
        from nfoursid.nfoursid import NFourSID

        cols_u = [f"u{j}" for j in range(ue.shape[0])]
        cols_y = [f"y{j}" for j in range(ye.shape[0])]
        df = pd.DataFrame(np.vstack([ue, ye]).T, columns=cols_u + cols_y)
        nf = NFourSID(df, output_columns=cols_y, input_columns=cols_u, num_block_rows=rows)
        nf.subspace_identification()
        ss, cov = nf.system_identification(rank=order)
        A, B, C, D = ss.a, ss.b, ss.c, ss.d
        n, p = A.shape[0], C.shape[0]
        Q, R, S = cov[:n, :n], cov[n:, n:], cov[:n, n:]
        try:
            P = la.solve_discrete_are(A.T, C.T, Q, R, s=S)
            K = (A @ P @ C.T + S) @ np.linalg.inv(C @ P @ C.T + R)
        except (ValueError, np.linalg.LinAlgError):
            K = None
        del p
    t = time.perf_counter() - t0
    out = {
        "A": np.asarray(A).tolist(),
        "B": np.asarray(B).tolist(),
        "C": np.asarray(C).tolist(),
        "D": np.asarray(D).tolist(),
        "K": None if K is None else np.asarray(K).tolist(),
        "time_s": t,
        "rss_peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        **extra,
    }
    print(json.dumps(out))


def run(record: str, method: str, args: argparse.Namespace, env: dict[str, str]) -> dict[str, Any]:
    py = sys.executable if method.startswith("ours") else str(ANCHOR_PY)
    cmd = [py, __file__, "--worker", "--record", record, "--method", method]
    cmd += ["--data", args.data, "--holdout", args.holdout, "--code", args.code]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    if p.returncode:
        return {"error": (p.stderr or p.stdout).strip().splitlines()[-1][-160:]}
    result: dict[str, Any] = json.loads(p.stdout.strip().splitlines()[-1])
    return result


# --------------------------------------------------------------------------- scoring


def respond(mats: dict[str, Any], u: np.ndarray, y: np.ndarray, predict: bool) -> np.ndarray | None:
    """Simulated (or one-step predicted) outputs from rest over the whole record."""
    A, B, C, D = (np.asarray(mats[k], dtype=np.float64) for k in "ABCD")
    K = mats.get("K")
    if predict and K is None:
        return None
    Kf = np.asarray(K, dtype=np.float64) if predict else np.zeros((A.shape[0], C.shape[0]))
    x = np.zeros(A.shape[0])
    out = np.empty_like(y)
    with np.errstate(all="ignore"):
        for k in range(y.shape[1]):
            yk = C @ x + D @ u[:, k]
            out[:, k] = yk
            x = A @ x + B @ u[:, k] + Kf @ (y[:, k] - yk)
    return out


def fit(y: np.ndarray, yh: np.ndarray | None) -> float:
    if yh is None or not np.all(np.isfinite(yh)):
        return float("nan")
    ref = np.linalg.norm(y - y.mean(axis=1, keepdims=True), axis=1)
    return float(np.mean(100.0 * (1.0 - np.linalg.norm(y - yh, axis=1) / ref)))


def score(r: dict[str, Any], u: np.ndarray, y: np.ndarray, ne: int) -> dict[str, Any]:
    ys = respond(r, u, y, predict=False)
    yp = respond(r, u, y, predict=True)
    assert ys is not None
    A = np.asarray(r["A"])
    out = {
        "sim": fit(y[:, ne:], ys[:, ne:]),
        "pred": fit(y[:, ne:], None if yp is None else yp[:, ne:]),
        "est_sim": fit(y[:, :ne], ys[:, :ne] + (y[:, :ne] - ys[:, :ne]).mean(axis=1)[:, None]),
        "rho": float(np.max(np.abs(np.linalg.eigvals(A)))),
        "n": A.shape[0],
    }
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--record", default="robot arm", help=argparse.SUPPRESS)
    ap.add_argument("--method", default="ours", help=argparse.SUPPRESS)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "daisy"))
    ap.add_argument("--holdout", default=str(ROOT / "bench" / "results" / "daisy-holdout"))
    ap.add_argument("--code", default=str(ROOT), help="repository whose observer is 'ours'")
    ap.add_argument("--skip", default="", help="methods to leave out, comma separated")
    ap.add_argument("--only", default="", help="only these methods, comma separated")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--records", default="", help="only these records, e.g. 'robot arm'")
    ap.add_argument(
        "--scan", default="", help="also ours at these fixed orders (order=None's check)"
    )
    args = ap.parse_args()
    if args.worker:
        worker(args)
        return 0
    data = Path(args.data).resolve()
    args.data, args.holdout = str(data), str(Path(args.holdout).resolve())
    env = dict(os.environ)
    if args.threads:
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            env[var] = str(args.threads)
    methods = [m for m in METHODS if m not in args.skip.split(",")]
    methods += [f"ours order={k}" for k in args.scan.split(",") if k]
    if args.only:
        methods = [m for m in methods if m in args.only.split(",")]
    if not ANCHOR_PY.exists():
        print("no bench/.anchors: run bench/identify.py once to create it; ours only")
        methods = [m for m in methods if m.startswith("ours")]
    print(f"data {data}; simulation and prediction fits on the validation part (mean %)")
    print(f"ours: the observer of {Path(args.code).resolve()}")
    for record in RECORDS:
        if args.records and record.split(" (")[0] not in args.records.split(","):
            continue
        if not record_path(data, Path(args.holdout), record).exists():
            print(f"\n### {record}: no {record_path(data, Path(args.holdout), record)}")
            continue
        u, y, ne = load(data, Path(args.holdout), record)
        order = RECORDS[record][4]
        print(f"\n### {record} (order {order}; estimate on {ne} of {u.shape[1]} samples)\n")
        print(
            "| method | states | sim fit % | pred fit % | est. fit % (reported) | time s "
            "| peak RSS MB | max abs eig A |\n|---|---|---|---|---|---|---|---|"
        )
        for method in methods:
            r = run(record, method, args, env)
            if "error" in r:
                print(f"| {method} | FAILED: {r['error']} | | | | | | |", flush=True)
                continue
            s = score(r, u, y, ne)
            rep = f" ({np.mean(r['fit_percent']):.1f})" if "fit_percent" in r else ""
            print(
                f"| {method} | {s['n']} | {s['sim']:.1f} | {s['pred']:.1f} "
                f"| {s['est_sim']:.1f}{rep} | {r['time_s']:.1f} | {r['rss_peak_mb']:.0f} "
                f"| {s['rho']:.5f} |",
                flush=True,
            )
            if method == "ours order=None":
                print(f"|  -> {r['order_reason']} | | | | | | | |")
            if method.startswith("ours"):
                for line in r["steps"] + [f"warning: {w}" for w in r["warnings"]]:
                    print(f"|  -> {line} | | | | | | | |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
