"""Identification benchmark: modescope's n4sid against the Python anchors, in one run.

Data: the public yardstick's Virgo-IP-like plant (``../shared/bench/simulate.py``: 15
lightly damped modes 0.035-2.4 Hz, 3 one-input experiments of 1800 s at 50 Hz = 90,000
samples, 3 LVDTs), generated into ``--data`` when missing. Scoring: the yardstick's own
``score()`` from ``bench_id.py`` (found = frequency error < 1 % and damping error < 30 % for
the pole nearest each excited mode), imported from ``--shared`` (or ``MODESCOPE_SHARED_BENCH``,
default ``../shared/bench`` next to the repository), never copied.

Per experiment, interleaved: ours (``.venv``, a subprocess of this file so that its peak RSS
is its own), then each anchor through ``bench_id.py`` in ``bench/.anchors`` (created with pip
when missing) at the native rate, then the anchors' best decimated setting (q = 5, 10 Hz)
for reference. Then ours on the three experiments merged into one 3-input model (segments),
scored against all 15 modes (the anchors take no segments).

Usage: ``.venv/bin/python bench/identify.py [--reps 3] [--anchors a,b] [--decimated a,b]
[--threads N] [--data DIR] [--shared DIR] [--quick]``. ``--threads`` sets OPENBLAS/OMP
threads for every process of the run, ours and the anchors' alike: 1 by default, because
on these shared 2-core machines OpenBLAS's spinning threads cost ours 2-4x in wall time
and CPU (measured: 5 s wall, 7 s CPU with 2 threads vs 1.8 s, 1.6 s with one); 0 leaves
the environment as it is. ``--quick`` runs ours only. ``--baseline DIR`` runs the
observer of another checkout (e.g. the previous release: ``git archive <commit> observer``
unpacked into DIR) as one more anchor, interleaved, with its time and CPU ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
ANCHOR_ENV = ROOT / "bench" / ".anchors"
ANCHOR_PY = ANCHOR_ENV / "bin" / "python"
ANCHOR_PKGS = [
    "numpy",
    "scipy",
    "control",
    "slycot",
    "nfoursid",
    "sippy-unipi",
    "koma-python",
    "pyoma-2",
    "filterpy",
    "numba",
    "pandas",
]
EXPS = ["x", "z", "ty"]
# The default run stays within a few minutes. At 50 Hz nfoursid asks for a 60 GiB array
# (anchor_results.md) and the PARSIM variants fail with "SVD did not converge"; at 10 Hz
# nfoursid takes about a minute and 5 GB per experiment: name them to include them, e.g.
# --anchors sippy-N4SID,sippy-MOESP,sippy-CVA,sippy-PARSIM-S,control-era
# --decimated sippy-PARSIM-S,sippy-N4SID,nfoursid
NATIVE = ["sippy-N4SID", "sippy-CVA", "control-era"]
DECIMATED = ["sippy-PARSIM-S", "sippy-N4SID"]


def shared_dir(arg: str | None) -> Path:
    p = arg or os.environ.get("MODESCOPE_SHARED_BENCH") or str(ROOT.parent / "shared" / "bench")
    path = Path(p).resolve()
    if not (path / "bench_id.py").exists():
        sys.exit(f"no bench_id.py in {path}: give --shared or MODESCOPE_SHARED_BENCH")
    return path


def ensure_data(data: Path, shared: Path) -> None:
    if all((data / f"exp_{e}.npz").exists() for e in EXPS) and (data / "truth.json").exists():
        return
    data.mkdir(parents=True, exist_ok=True)
    print(f"generating the bench data into {data} ...", flush=True)
    subprocess.run([sys.executable, str(shared / "simulate.py"), str(data)], check=True)


def ensure_anchors() -> bool:
    if ANCHOR_PY.exists():
        return True
    print(f"creating the anchors' environment {ANCHOR_ENV} ...", flush=True)
    try:
        subprocess.run([sys.executable, "-m", "venv", str(ANCHOR_ENV)], check=True)
        pip = [str(ANCHOR_PY), "-m", "pip", "install", "--quiet"]
        subprocess.run([*pip, "--upgrade", "pip"], check=True)
        subprocess.run([*pip, *ANCHOR_PKGS], check=True)
    except (subprocess.CalledProcessError, OSError) as exc:
        print(f"anchors unavailable: {exc}", flush=True)
        return False
    return True


# --------------------------------------------------------------------------- worker (ours)


def worker(args: argparse.Namespace) -> None:
    """Run our n4sid on one experiment (or all merged), print one JSON line."""
    import numpy as np
    import scipy.linalg as la

    sys.path.insert(0, str(Path(args.code or ROOT).resolve()))
    sys.path.insert(0, str(Path(args.shared)))
    from bench_id import score  # the yardstick's definition of "found"

    from observer import n4sid

    truth = json.loads((Path(args.data) / "truth.json").read_text())
    if args.exp == "merged":
        us, ys = [], []
        for j, e in enumerate(EXPS):
            d = np.load(Path(args.data) / f"exp_{e}.npz")
            u = np.zeros((3, len(d["u"])))
            u[j] = d["u"]
            us.append(u)
            ys.append(d["y"].T)
        truth["experiments"]["merged"] = {"excited": [True] * len(truth["modes"])}
        u_in: Any = us
        y_in: Any = ys
        small: tuple[Any, Any] = ([x[:, :6000] for x in us], [x[:, :6000] for x in ys])
    else:
        d = np.load(Path(args.data) / f"exp_{args.exp}.npz")
        u_in, y_in = d["u"][None, :], d["y"].T
        small = (u_in[:, :6000], y_in[:, :6000])
    n4sid(small[0], small[1], dt_s=0.02, order=10)  # imports and first-call costs
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    times, cpu = [], []
    res = None
    for _ in range(args.reps):
        t0, c0 = time.perf_counter(), time.process_time()
        res = n4sid(u_in, y_in, dt_s=0.02, order=None if args.order == "auto" else 30)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    assert res is not None
    m = res.model
    sc = score(m.A, truth, args.exp, 0.02)
    assert m.K is not None
    out = {
        "anchor": "modescope",
        "exp": args.exp,
        "times_s": times,
        "time_median_s": float(np.median(times)),
        "cpu_median_s": float(np.median(cpu)),
        "rss_peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "rss_baseline_mb": base,
        "score": sc,
        "kalman": {"rho_A_minus_KC": float(np.max(np.abs(la.eigvals(m.A - m.K @ m.C))))},
        "decimation": res.decimation,
        "timings_s": res.timings_s,
        "noise_model": m.metadata.get("noise_model"),
        "order": res.order,
        "order_reason": res.order_reason,
        "n_states": m.n_states,
        "steps": list(res.steps),
    }
    print(json.dumps(out))


def run_ours(
    exp: str,
    reps: int,
    data: Path,
    shared: Path,
    env: dict[str, str],
    order: str = "30",
    code: str | None = None,
) -> dict[str, Any]:
    cmd = [sys.executable, __file__, "--worker", "--exp", exp, "--reps", str(reps)]
    cmd += ["--order", order] + (["--code", code] if code else [])
    cmd += ["--data", str(data), "--shared", str(shared)]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    if p.returncode:
        return {"anchor": "modescope", "exp": exp, "error": p.stderr.strip()[-300:]}
    result: dict[str, Any] = json.loads(p.stdout.strip().splitlines()[-1])
    return result


def run_anchor(
    name: str, exp: str, reps: int, q: int, data: Path, shared: Path, env: dict[str, str]
) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "r.json"
        cmd = [str(ANCHOR_PY), str(shared / "bench_id.py"), name, "--exp", exp]
        cmd += ["--reps", str(reps), "--data", str(data), "--out", str(out)]
        if q > 1:
            cmd += ["--decimate", str(q), "--n", "90000"]
        p = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
        if not out.exists():
            return {"anchor": name, "exp": exp, "error": (p.stderr or p.stdout).strip()[-200:]}
        result: dict[str, Any] = json.loads(out.read_text())
        return result


# --------------------------------------------------------------------------- table


def row(r: dict[str, Any], label: str) -> str:
    if r.get("error") and not r.get("score"):
        return f"| {label} | FAILED: {str(r['error'])[:90]} | | | | | |"
    s = r["score"]
    t = r.get("time_median_s")
    cpu = r.get("cpu_median_s")
    kc = (r.get("kalman") or {}).get("rho_A_minus_KC")
    rss = r.get("rss_peak_mb", 0.0)
    return (
        f"| {label} | {s['n_found_1pct_30pct']}/{s['n_excited']} "
        f"| {100 * s['f_err_median']:.3f} / {100 * s['f_err_max']:.2f} "
        f"| {100 * s['z_err_median']:.2f} / {100 * s['z_err_max']:.1f} "
        f"| {t:.2f} ({len(r.get('times_s', []))}){'' if cpu is None else f', CPU {cpu:.2f}'} "
        f"| {rss:.0f} "
        f"| {s['spectral_radius']:.5f} / {'-' if kc is None else f'{kc:.5f}'} |"
    )


HEADER = (
    "| method | found / excited | f err median / max % | ζ err median / max % "
    "| time s (runs) | peak RSS MB | max abs eig A / A-KC |\n|---|---|---|---|---|---|---|"
)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--exp", default="x", help=argparse.SUPPRESS)
    ap.add_argument("--order", default="30", help=argparse.SUPPRESS)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--anchor-reps", type=int, default=1)
    ap.add_argument("--anchors", default=",".join(NATIVE))
    ap.add_argument("--decimated", default=",".join(DECIMATED))
    ap.add_argument("--threads", type=int, default=1, help="BLAS threads, 0 = as set")
    ap.add_argument("--data", default=None)
    ap.add_argument("--shared", default=None)
    ap.add_argument("--quick", action="store_true", help="ours only")
    ap.add_argument("--json", default=None, help="write every result here")
    ap.add_argument(
        "--baseline",
        default=None,
        help="another checkout (e.g. the previous release) run as an anchor, interleaved",
    )
    ap.add_argument("--code", default=None, help=argparse.SUPPRESS)
    args, _unknown = ap.parse_known_args()
    if args.worker:
        worker(args)
        return 0
    shared = shared_dir(args.shared)
    data = Path(args.data or (ROOT / "bench" / "results" / "benchdata")).resolve()
    ensure_data(data, shared)
    env = dict(os.environ)
    if args.threads:
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            env[var] = str(args.threads)
    use_anchors = not args.quick and ensure_anchors()
    native = [a for a in args.anchors.split(",") if a] if use_anchors else []
    decim = [a for a in args.decimated.split(",") if a] if use_anchors else []
    print(f"data {data}, threads {args.threads or 'default'}, ours x{args.reps}", flush=True)
    results: list[dict[str, Any]] = []
    summary: dict[str, dict[str, Any]] = {}
    for exp in EXPS:
        print(f"\n### experiment {exp}\n\n{HEADER}", flush=True)
        rows: list[tuple[str, dict[str, Any]]] = []
        jobs: list[tuple[str, str | None, int]] = [("modescope n4sid (50 Hz)", None, 1)]
        if args.baseline:
            jobs.append(("baseline n4sid (50 Hz)", "baseline", 1))
        jobs.append(("modescope n4sid, order=None (50 Hz)", "auto", 1))
        jobs += [(f"{a} (50 Hz)", a, 1) for a in native]
        jobs += [(f"{a} (10 Hz, q=5)", a, 5) for a in decim]
        for label, anchor, q in jobs:
            if anchor is None:
                r = run_ours(exp, args.reps, data, shared, env)
            elif anchor == "auto":
                r = run_ours(exp, args.reps, data, shared, env, order="auto")
            elif anchor == "baseline":
                r = run_ours(exp, args.reps, data, shared, env, code=args.baseline)
            else:
                r = run_anchor(anchor, exp, args.anchor_reps, q, data, shared, env)
            rows.append((label, r))
            results.append({"label": label, **r})
            print(row(r, label), flush=True)
            if anchor in (None, "auto") and "order" in r:
                why = f"order {r['order']}, {r.get('n_states')} states: {r['order_reason']}"
                print(f"|  -> {why} | | | | | | |", flush=True)
        summary[exp] = dict(rows)
        print_ratios(rows)
    merged = run_ours("merged", args.reps, data, shared, env)
    results.append({"label": "modescope merged", **merged})
    print(f"\n### merged 3-input model (all 15 modes)\n\n{HEADER}")
    print(row(merged, "modescope n4sid, 3 segments (50 Hz)"))
    for step in merged.get("steps", []):
        print(f"|  -> {step} | | | | | | |")
    if args.baseline:
        base = run_ours("merged", args.reps, data, shared, env, code=args.baseline)
        print(row(base, "baseline n4sid, 3 segments (50 Hz)"))
        print_ratios([("merged", merged), ("baseline merged", base)])
    print_totals(summary, merged)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


def print_ratios(rows: list[tuple[str, dict[str, Any]]]) -> None:
    ours = rows[0][1]
    if "score" not in ours:
        return
    s0, t0 = ours["score"], ours["time_median_s"]
    out = []
    for label, r in rows[1:]:
        if "score" not in r or not r.get("time_median_s"):
            out.append(f"{label}: failed")
            continue
        s = r["score"]
        out.append(
            f"{label}: found {s0['n_found_1pct_30pct']} vs {s['n_found_1pct_30pct']}, "
            f"ζ err median {s['z_err_median'] / max(s0['z_err_median'], 1e-12):.1f}x lower, "
            f"time {r['time_median_s'] / t0:.2f}x"
            + (
                f", CPU {r['cpu_median_s'] / ours['cpu_median_s']:.2f}x"
                if r.get("cpu_median_s") and ours.get("cpu_median_s")
                else ""
            )
        )
    print("\nratios (ours vs each):\n  " + "\n  ".join(out))


def print_totals(summary: dict[str, dict[str, Any]], merged: dict[str, Any]) -> None:
    print("\n### totals over the three one-input experiments")
    labels = list(next(iter(summary.values())).keys())
    for label in labels:
        found = exc = 0
        ok = True
        for exp in EXPS:
            r = summary[exp].get(label, {})
            if "score" not in r:
                ok = False
                continue
            found += r["score"]["n_found_1pct_30pct"]
            exc += r["score"]["n_excited"]
        print(f"  {label}: {found}/{exc}{'' if ok else ' (some runs failed)'}")
    if "score" in merged:
        s = merged["score"]
        print(
            f"  merged: {s['n_found_1pct_30pct']}/{s['n_excited']}, "
            f"ζ err median {100 * s['z_err_median']:.2f} %, {merged['time_median_s']:.2f} s"
        )


if __name__ == "__main__":
    sys.exit(main())
