"""Observer throughput, side by side with the anchors, in one run with interleaved repetitions.

Problem (issue 2's floor): a 30-state observer of a lightly damped 15-mode plant (1 excitation,
3 LVDTs), 4 inputs [u, y1..y3] -> 33 outputs [x^ (30), y^ (3)], 90,000 samples (1800 s at 50 Hz).
K from the DARE (process noise through the actuator plus a small floor, 1 % LVDT noise).

Methods, all on the same data, interleaved rep by rep:
  ours_batch         observer.KalmanObserver.run (exact block lifting, modal boundary states,
                     chunks on 2 worker threads with BLAS at one thread each: the default)
  ours_batch_1w      the same with workers=1 (everything in the calling thread)
  ours_batch_out     the default run writing into one reused result buffer (run(u, y, out=buf),
                     as a server worker running block after block can)
  ours_batch_blas2   the default run with BLAS at two threads around the call (a user without
                     OPENBLAS_NUM_THREADS=1: the workers then take the shared one-thread limit)
  ours_stream_1s     KalmanObserver.update on 50-sample chunks (1 s), state carried
  numpy_loop         plain per-sample recursion (the reference for the errors)
  scipy_dlsim        scipy.signal.dlsim on the observer system
  control_forced     control.forced_response on the observer system
  nfoursid_kalman    nfoursid.kalman.Kalman.step (anchors env, subprocess; 1,000 samples)
  filterpy_kf        filterpy KalmanFilter predict+update (anchors env, subprocess; 10,000 samples)

Prints samples/s per method, our ratio against each anchor, and the max error relative to the plain
recursion (max |out - ref| / max |ref|), with the load average over each method's reps and the
process CPU time per call beside the wall time (the machine is shared: compare runs only at a
similar load; the two-worker figure needs two idle cores, and a wall time far above the CPU time
means other processes held the cores).
Usage: .venv/bin/python bench/observer.py [--reps 5] [--threads N]  (--threads sets OPENBLAS/OMP
threads for this process only; default 1, 0 = as set).

Before and after a change: ``--baseline DIR`` with another revision's tree in DIR
(``git archive REV | tar -x -C DIR``) also runs that tree's observer in this process, rep by
rep between ours, as base_batch, base_batch_1w, base_batch_out and base_stream_1s, and prints
each ours / base ratio and both against the anchors.
"""

from __future__ import annotations

import argparse
import atexit
import importlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType

ap = argparse.ArgumentParser()
ap.add_argument("--reps", type=int, default=5)
ap.add_argument(
    "--threads",
    type=int,
    default=1,
    help="BLAS threads for this process (default 1: spinning OpenBLAS threads cost 2-10x on "
    "these shared 2-core machines); 0 leaves the environment as it is",
)
ap.add_argument("--no-anchors", action="store_true")
ap.add_argument("--json", type=str, default=None, help="write the results here")
ap.add_argument(
    "--baseline",
    type=Path,
    default=None,
    help="another revision's tree (git archive REV | tar -x -C DIR): its observer runs beside ours",
)
args, _unknown = ap.parse_known_args()
if args.threads:
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(args.threads)

import numpy as np  # noqa: E402
import scipy.linalg as la  # noqa: E402
import scipy.signal as sig  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from collections.abc import Callable  # noqa: E402
from typing import Any  # noqa: E402

from observer import (  # noqa: E402
    KalmanObserver,
    ObserverOutput,
    StateSpaceModel,
    observer_system,
)


def load_baseline(tree: Path) -> ModuleType:
    """Import another tree's ``observer`` package beside ours (both stay usable).

    Our modules leave ``sys.modules`` while the baseline imports (so its relative imports
    bind to its own files), then come back; the baseline's modules are kept alive only by
    the returned package.
    """

    def take() -> dict[str, ModuleType]:
        return {
            k: sys.modules.pop(k)
            for k in list(sys.modules)
            if k == "observer" or k.startswith("observer.")
        }

    ours = take()
    sys.path.insert(0, str(tree.resolve()))
    try:
        base = importlib.import_module("observer")
    finally:
        sys.path.remove(str(tree.resolve()))
        take()
        sys.modules.update(ours)
    if Path(base.__file__ or "").resolve().parent != (tree / "observer").resolve():
        raise SystemExit(f"--baseline {tree}: imported {base.__file__} instead")
    return base


ANCHOR_PY = ROOT / "bench" / ".anchors" / "bin" / "python"
FS_HZ, N, N_MODES = 50.0, 90_000, 15


def plant(
    seed: int = 2011,
) -> tuple[StateSpaceModel, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A Virgo-IP-like 15-mode plant (0.03-5 Hz, damping 0.5-5 %), ZOH at 50 Hz, and its data."""
    rng = np.random.default_rng(seed)
    f = np.geomspace(0.03, 5.0, N_MODES) * rng.uniform(0.97, 1.03, N_MODES)
    zeta = rng.uniform(0.005, 0.05, N_MODES)
    blocks = []
    for fi, zi in zip(f, zeta, strict=True):
        w = 2 * np.pi * fi
        s, wd = -zi * w, w * np.sqrt(1 - zi**2)
        blocks.append(np.array([[s, wd], [-wd, s]]))
    Ac = la.block_diag(*blocks)
    n = Ac.shape[0]
    Bc = rng.standard_normal((n, 1))
    C = rng.standard_normal((3, n)) / np.sqrt(n)
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n:] = Ac, Bc
    E = la.expm(aug / FS_HZ)
    A, B = E[:n, :n], E[:n, n:]
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))  # mix: the model is not modal
    A, B, C = Q.T @ A @ Q, Q.T @ B, C @ Q
    D = np.zeros((3, 1))
    u = rng.standard_normal((1, N))
    x = np.zeros(n)
    w = 0.05 * rng.standard_normal((1, N))
    Y = np.empty((3, N))
    for k in range(N):
        Y[:, k] = C @ x
        x = A @ x + B[:, 0] * (u[0, k] + w[0, k])
    noise_std = 0.01 * Y.std(axis=1)
    y = Y + noise_std[:, None] * rng.standard_normal((3, N))
    Qn = 0.05**2 * (B @ B.T) + 1e-8 * np.eye(n)
    Rn = np.diag(noise_std**2)
    return StateSpaceModel(A, B, C, D, 1 / FS_HZ), u, y, Qn, Rn


m, u, y, Qn, Rn = plant()
obs = KalmanObserver(m, process_noise=Qn, measurement_noise=Rn)
obs_1w = KalmanObserver(m, gains=obs.gains, workers=1)
K = obs.gains.predictor_gain
osys = observer_system(m, obs.gains)
F, G, H, J = osys.A, osys.B, osys.C, osys.D
V = np.vstack([u, y])  # (4, N)
n, q = m.n_states, osys.n_outputs
print(
    f"problem: {n} states, {osys.n_inputs} inputs, {q} outputs, {N} samples; "
    f"rho(A-KC) = {obs.gains.observer_spectral_radius:.6f}; workers {obs.workers}; "
    f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores",
    flush=True,
)


def spare_cores() -> float:
    """Speed-up of two threads over one on a fixed GEMM job: what a second core gives now."""
    from concurrent.futures import ThreadPoolExecutor

    a = np.random.default_rng(0).standard_normal((2, 600, 600))

    def job(i: int) -> None:
        for _ in range(6):
            a[i] @ a[i]

    t0 = time.perf_counter()
    job(0)
    job(1)
    t1 = time.perf_counter()
    with ThreadPoolExecutor(2) as ex:
        list(ex.map(job, (0, 1)))
    return (t1 - t0) / (time.perf_counter() - t1)


def fresh_result_buffer() -> np.ndarray:
    """What every method pays for a fresh (N, 33) result: allocate and first-touch 24 MB."""
    a = np.empty((N, q))
    a.fill(0.0)
    return a


def numpy_loop() -> np.ndarray:
    X = np.empty((n, N))
    x = np.zeros(n)
    for k in range(N):
        X[:, k] = x
        x = F @ x + G @ V[:, k]
    return H @ X + J @ V


def ours_batch() -> ObserverOutput:
    return obs.run(u, y)


def ours_batch_1w() -> ObserverOutput:
    return obs_1w.run(u, y)


OUT_BUF = np.empty((N, q))


def ours_batch_out() -> ObserverOutput:
    return obs.run(u, y, out=OUT_BUF)


try:
    from threadpoolctl import ThreadpoolController

    _BLAS_CTL = ThreadpoolController().select(user_api="blas")
except ImportError:  # pragma: no cover
    _BLAS_CTL = None


def ours_batch_blas2() -> ObserverOutput:
    return obs.run(u, y)


def ours_stream() -> list[ObserverOutput]:
    obs.reset()
    step = int(FS_HZ)
    return [obs.update(u[:, i : i + step], y[:, i : i + step]) for i in range(0, N, step)]


base_methods: dict[str, Callable[[], Any]] = {}
if args.baseline is not None:
    _base = load_baseline(args.baseline)
    _bm = _base.StateSpaceModel(m.A, m.B, m.C, m.D, m.dt_s)
    base_obs = _base.KalmanObserver(_bm, process_noise=Qn, measurement_noise=Rn)
    base_obs_1w = _base.KalmanObserver(_bm, gains=base_obs.gains, workers=1)
    BASE_BUF = np.empty((N, q))

    def base_stream() -> list[Any]:
        base_obs.reset()
        step = int(FS_HZ)
        return [base_obs.update(u[:, i : i + step], y[:, i : i + step]) for i in range(0, N, step)]

    base_methods = {
        "base_batch": lambda: base_obs.run(u, y),
        "base_batch_1w": lambda: base_obs_1w.run(u, y),
        "base_batch_out": lambda: base_obs.run(u, y, out=BASE_BUF),
        "base_stream_1s": base_stream,
    }
    print(f"baseline: {_base.__file__}", flush=True)


def as_matrix(res: Any) -> np.ndarray:
    """(33, N) [x^; y^] of any method, built after the clock stops (not part of the timing)."""
    if isinstance(res, list):
        return np.vstack([np.hstack([p.states for p in res]), np.hstack([p.outputs for p in res])])
    if hasattr(res, "states"):  # an ObserverOutput, ours or the baseline's
        return np.vstack([res.states, res.outputs])
    return np.asarray(res)


def scipy_dlsim() -> np.ndarray:
    _, yo, _ = sig.dlsim((F, G, H, J, m.dt_s), V.T)
    return np.asarray(yo).T


try:
    import control as ct

    csys = ct.ss(F, G, H, J, m.dt_s)

    def control_forced() -> np.ndarray:
        return np.asarray(ct.forced_response(csys, U=V).outputs)

except ImportError:  # pragma: no cover
    control_forced = None  # type: ignore[assignment]

ANCHOR_SCRIPT = r"""
import json, sys, time, warnings
import numpy as np
warnings.filterwarnings("ignore")
d = np.load(sys.argv[1])
A, B, C, D, Q, R, u, y = (d[k] for k in ("A", "B", "C", "D", "Q", "R", "u", "y"))
n = A.shape[0]
res = {}
try:
    from nfoursid.kalman import Kalman
    from nfoursid.state_space import StateSpace
    Nd = 1000
    cov = np.block([[R, np.zeros((3, n))], [np.zeros((n, 3)), Q]])
    t0 = time.perf_counter()
    kf = Kalman(StateSpace(A, B, C, D), cov)
    for k in range(Nd):
        kf.step(y[:, k:k + 1], u[:, k:k + 1])
    t = time.perf_counter() - t0
    res["nfoursid_kalman"] = {"samples": Nd, "time_s": t,
        "P_max": float(np.abs(kf.p_predicteds[-1]).max())}
except Exception as e:
    res["nfoursid_kalman"] = {"error": f"{type(e).__name__}: {e}"}
try:
    from filterpy.kalman import KalmanFilter
    Nf = 10000
    t0 = time.perf_counter()
    kf = KalmanFilter(dim_x=n, dim_z=3, dim_u=1)
    kf.F, kf.H, kf.B, kf.Q, kf.R = A, C, B, Q, R
    for k in range(Nf):
        kf.predict(u=u[:, k])
        kf.update(y[:, k])
    t = time.perf_counter() - t0
    res["filterpy_kf"] = {"samples": Nf, "time_s": t, "P_max": float(np.abs(kf.P).max())}
except Exception as e:
    res["filterpy_kf"] = {"error": f"{type(e).__name__}: {e}"}
print(json.dumps(res))
"""

tmpdir = tempfile.mkdtemp(prefix="bench_observer_")
atexit.register(shutil.rmtree, tmpdir, ignore_errors=True)
data_path = os.path.join(tmpdir, "problem.npz")
np.savez(data_path, A=m.A, B=m.B, C=m.C, D=m.D, Q=Qn, R=Rn, u=u, y=y)
script_path = os.path.join(tmpdir, "anchor.py")
Path(script_path).write_text(ANCHOR_SCRIPT)


def anchors() -> dict[str, dict[str, float]]:
    out = subprocess.run(
        [str(ANCHOR_PY), script_path, data_path], capture_output=True, text=True, timeout=600
    )
    if out.returncode:
        return {"anchors": {"error": out.stderr.strip()[-300:]}}
    return json.loads(out.stdout.strip().splitlines()[-1])


methods = {
    "fresh_24MB_buffer": fresh_result_buffer,
    "ours_batch": ours_batch,
    "ours_batch_1w": ours_batch_1w,
    "ours_batch_out": ours_batch_out,
    "ours_stream_1s": ours_stream,
    **base_methods,
    "numpy_loop": numpy_loop,
}
if _BLAS_CTL is not None:
    methods["ours_batch_blas2"] = ours_batch_blas2
methods["scipy_dlsim"] = scipy_dlsim
if control_forced is not None:
    methods["control_forced"] = control_forced
use_anchors = ANCHOR_PY.exists() and not args.no_anchors
times: dict[str, list[float]] = {k: [] for k in methods}
loads: dict[str, list[float]] = {k: [] for k in methods}
cpus: dict[str, list[float]] = {k: [] for k in methods}  # process CPU time, all threads
ext: dict[str, list[dict[str, float]]] = {}
outs: dict[str, np.ndarray] = {}
ours_batch()  # warm-up (allocations, BLAS and worker threads)
ours_batch_1w()
for name in ("base_batch", "base_batch_1w"):
    if name in methods:
        methods[name]()
spare = [spare_cores()]
for rep in range(args.reps):
    # every other rep in reverse order: no method always runs just after the same other
    for name, fn in list(methods.items())[:: -1 if rep % 2 else 1]:
        if name == "numpy_loop" and rep >= 2:
            continue  # ~1 s each; two repetitions are enough for the reference
        limiter = None
        if name == "ours_batch_blas2" and _BLAS_CTL is not None:
            limiter = _BLAS_CTL.limit(limits=2)  # set outside the timing
        t0, c0 = time.perf_counter(), time.process_time()
        res = fn()
        times[name].append(time.perf_counter() - t0)
        cpus[name].append(time.process_time() - c0)
        if limiter is not None:
            limiter.restore_original_limits()
        loads[name].append(os.getloadavg()[0])
        outs[name] = as_matrix(res)
        del res
    if use_anchors and rep < 2:
        for k, v in anchors().items():
            ext.setdefault(k, []).append(v)

spare.append(spare_cores())
ref = outs["numpy_loop"]
scale = float(np.abs(ref).max())
rows: dict[str, dict[str, float | str | None]] = {}
for name, ts in times.items():
    t = float(np.median(ts))
    if name == "fresh_24MB_buffer":
        rows[name] = {
            "samples_per_s": N / t,
            "best_samples_per_s": N / min(ts),
            "median_s": t,
            "max_rel_err": None,
            "reps": len(ts),
            "note": f"not a method: {t * 1e3:.1f} ms median, {min(ts) * 1e3:.1f} ms best",
        }
        continue
    err = float(np.abs(outs[name] - ref).max()) / scale
    ld = loads[name]
    rows[name] = {
        "samples_per_s": N / t,
        "best_samples_per_s": N / min(ts),
        "median_s": t,
        "max_rel_err": err,
        "reps": len(ts),
        "cpu_median_s": float(np.median(cpus[name])),
        "note": f"{t * 1e3:.1f} ms median (CPU {np.median(cpus[name]) * 1e3:.1f} ms); "
        f"load {min(ld):.2f}-{max(ld):.2f} over its reps",
    }
for name, vals in ext.items():
    good = [v for v in vals if "time_s" in v]
    if not good:
        rows[name] = {"error": str(vals[0].get("error"))}
        continue
    t = float(np.median([v["time_s"] for v in good]))
    rows[name] = {
        "samples_per_s": good[0]["samples"] / t,
        "best_samples_per_s": good[0]["samples"] / min(v["time_s"] for v in good),
        "median_s": t,
        "max_rel_err": None,
        "reps": len(good),
        "note": f"{int(good[0]['samples'])} samples, P max {good[0].get('P_max', float('nan')):.3g}",
    }

ours = rows["ours_batch"]["samples_per_s"]
assert isinstance(ours, float)
print(
    f"\n{'method':18s} {'median samples/s':>17s} {'best':>12s} {'ours_batch x':>13s} "
    f"{'max rel err':>12s}  note"
)
for name, r in rows.items():
    if "error" in r:
        print(f"{name:18s} {'error':>14s}  {r['error']}")
        continue
    sps = r["samples_per_s"]
    assert isinstance(sps, float)
    err = r["max_rel_err"]
    err_s = f"{err:.2e}" if isinstance(err, float) else "-"
    best = r["best_samples_per_s"]
    assert isinstance(best, float)
    print(
        f"{name:18s} {sps:17,.0f} {best:12,.0f} {ours / sps:13.1f} {err_s:>12s}  "
        f"{r.get('note', '')}"
    )
floor = 10e6
best_ours = rows["ours_batch"]["best_samples_per_s"]
assert isinstance(best_ours, float)
one = rows["ours_batch_1w"]["samples_per_s"]
assert isinstance(one, float)
print(
    f"\ntwo workers / one worker at the median: {ours / one:.2f}x; two threads on a plain "
    f"GEMM job gave {spare[0]:.2f}x before and {spare[1]:.2f}x after (about 1 when another "
    f"process holds the second core, 2 when it is idle)"
)
print(
    f"floor: ours_batch median {ours / 1e6:.2f} M, best {best_ours / 1e6:.2f} M samples/s "
    f"vs 10 M ({'met' if ours >= floor else 'NOT met'} at the median); error "
    f"{rows['ours_batch']['max_rel_err']:.2e} vs 1e-9; load average {os.getloadavg()[0]:.2f} "
    f"on {os.cpu_count()} cores"
)
# The same floor in units of the anchors, which run in this process beside ours: the
# issue set 10 M where scipy.signal.dlsim ran 0.24 M and control.forced_response 0.20 M
# on its machine, so 10 M is 42x dlsim and 50x control there. This ratio does not move
# with the host's speed (a busy host slowed every method here by up to 1.6x at once).
for anchor, issue_sps in (("scipy_dlsim", 0.24e6), ("control_forced", 0.20e6)):
    a_sps = rows.get(anchor, {}).get("samples_per_s")
    if isinstance(a_sps, float):
        need = floor / issue_sps
        print(
            f"floor in {anchor} units: ours_batch {ours / a_sps:.1f}x {anchor} in this run vs "
            f"{need:.0f}x where the issue measured it "
            f"({'met' if ours / a_sps >= need else 'NOT met'})"
        )
if base_methods:
    print("\nagainst the baseline (median samples/s, ours / base; above 1: ours faster):")
    for name in base_methods:
        mine = rows[name.replace("base_", "ours_")]["samples_per_s"]
        theirs = rows[name]["samples_per_s"]
        assert isinstance(mine, float)
        assert isinstance(theirs, float)
        line = f"  {name.replace('base_', 'ours_'):16s} / {name:16s} {mine / theirs:6.3f}"
        for anchor in ("scipy_dlsim", "control_forced"):
            a_sps = rows.get(anchor, {}).get("samples_per_s")
            if isinstance(a_sps, float):
                line += f"; {anchor} x: ours {mine / a_sps:6.1f}, base {theirs / a_sps:6.1f}"
        print(line)
if args.json:
    Path(args.json).write_text(json.dumps(rows, indent=1))
