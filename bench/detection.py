"""Drift alarms in operation on hold-out plants: the table of issue 11, point 5.

Run by hand (not a test)::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/detection.py            # full: hours
    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/detection.py --quick    # shorter runs

Each plant is a member of the family (``superattenuator_plant(seed, variation=1)``; seed 0
the nominal demo plant). Its model is identified as a new user would (three 1800 s
open-loop excitations, ``identify_recordings`` with the server's defaults, order 30) and
cached per seed under ``bench/results/detection_models`` so re-runs only replay. Every
session is ambient only (no calibration drive), replayed through the server's own
:class:`Pipeline` and :class:`AlarmEngine` as fast as possible, loops open and closed
(:func:`recordings.sim.damping_loops`):

- ``drift``: the IP flex joints warm so that IP-x drifts -3 % over 30 min from ``T_ON``;
  every IP mode drifting 2.5 % or more must fire within 45 min (open) or 3 h (closed);
- ``step``: the best-excited chain mode above 0.3 Hz steps by +1 % at ``T_ON``: 10 min;
- ``stationary``: 8 h (``--quick``: 2 h): no frequency or damping alarm at all.

A frequency or damping alarm on a mode that did not move, in any run, is a false alarm.
Beside each measured delay the table gives the delay of an estimator at the physics
bound ``sigma_f / f = sqrt(zeta / (2 pi f T))`` (``zeta`` as operated, ``T`` the mode's
window) through the same CUSUM (:func:`bound_delay`), and for every tracked mode of the
stationary run the measured window-to-window scatter over that bound.

``--statistic glr`` runs the frequency alarms through the GLR change detector
(:mod:`server.services.alarms.glr`) and gives its bound delay
(:func:`detection_runs.glr_bound_delay`); its baseline is the data before the onset, so
``--drift-onset 10800`` lets the mode be watched for 3 h before the drift, as in operation.

The hold-out seeds (:data:`HOLDOUT_SEEDS`) are never used to tune anything; tuning used
:data:`TUNING_SEEDS` only (``--seeds 0,201,202``). The GLR's threshold is tuned on no plant
at all (simulated Gaussian estimates, ``bench/detection_glr.py``).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from detection_runs import (
    CACHE_DIR,
    T_ON,
    bound_delay,
    case_plan,
    identify,
    run_case,
)

from observer import cusum_arl, cusum_threshold
from server.services.alarms import Thresholds
from server.settings import Settings

#: Plants no tuning ever looked at.
HOLDOUT_SEEDS = (301, 302, 303, 304, 305)
#: Plants the detectors were tuned on (0: the nominal demo plant).
TUNING_SEEDS = (0, 201, 202)

FLOOR_S = {"open": 45 * 60.0, "closed": 3 * 3600.0}
STEP_FLOOR_S = 600.0


def _minutes(s: float) -> str:
    return "none" if not math.isfinite(s) else f"{s / 60:.0f}m"


def _row(seed: int, loops: str, res: dict[str, dict[str, Any]]) -> tuple[list[str], bool]:
    """One table row from the seed's three runs in one loop condition; and PASS."""
    ok = True
    drift, step, stat = res["drift"], res["step"], res["stationary"]
    cells = []
    for m in drift["drifting"]:
        passed = m["delay_s"] <= FLOOR_S[loops]
        ok &= passed
        why = "" if m["tracked"] else " untracked"
        cells.append(
            f"{m['name']} {100 * m['drift']:+.1f}% {_minutes(m['delay_s'])}"
            f" (bound {_minutes(m['bound_s'])}){why}{'' if passed else ' FAIL'}"
        )
    sm = step["stepped"]
    s_ok = sm is None or sm["delay_s"] <= STEP_FLOOR_S
    ok &= s_ok
    step_cell = (
        "no chain mode"
        if sm is None
        else f"{sm['name']} {_minutes(sm['delay_s'])} (bound {_minutes(sm['bound_s'])})"
        + ("" if s_ok else " FAIL")
    )
    fa_stat = len(stat["false"])
    fa_other = len(drift["false"]) + len(step["false"])
    ok &= fa_stat == 0 and fa_other == 0
    ratios = [f"{r['name']} {r['ratio']:.2f}" for r in stat["scatter"]]
    worst = max((r["ratio"] for r in stat["scatter"]), default=math.nan)
    ok &= bool(worst <= 1.5)
    return [
        f"{seed}",
        loops,
        "; ".join(cells) or "no IP mode drifts 2.5 %",
        step_cell,
        f"{fa_stat} / {fa_other}",
        f"max {worst:.2f}: " + ", ".join(ratios),
        "PASS" if ok else "FAIL",
    ], ok


def _arl_statement(th: Thresholds, window_s: float, k: float) -> str:
    """The CUSUM's calibrated false-alarm rate from its run-length calculation."""
    fa = th.false_alarms_per_day or math.inf
    per_day = 86400.0 / window_s
    h = max(th.cusum_min_h, cusum_threshold(k, 2.0 * per_day / fa))
    arl = cusum_arl(k, h)
    rate = 2.0 * per_day / arl  # two one-sided sums
    return (
        f"CUSUM calibration (Siegmund's ARL0, observer.drift.cusum_arl): k = {k}, h = {h:.2f} "
        f"for {window_s:.0f} s windows ({per_day:.0f} independent a day): one-sided ARL0 = "
        f"{arl:.3g} windows = {arl / per_day:.0f} days, two-sided rate {rate:.4f} per mode per "
        f"day = {30 * rate:.2f} per mode per 30 days (floor <= 1)"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default=",".join(map(str, HOLDOUT_SEEDS)))
    ap.add_argument("--loops", default="open,closed")
    ap.add_argument("--quick", action="store_true", help="shorter runs (2 h stationary)")
    ap.add_argument("--jobs", type=int, default=2, help="replays run side by side")
    ap.add_argument("--cache-dir", type=Path, default=CACHE_DIR)
    ap.add_argument("--only", choices=["drift", "step", "stationary"], default=None)
    ap.add_argument(
        "--statistic", choices=["cusum", "glr"], default="cusum", help="frequency detector"
    )
    ap.add_argument(
        "--drift-onset",
        type=float,
        default=T_ON,
        help="IP drift onset, s (the GLR learns its baseline from the hours before it)",
    )
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    loops = args.loops.split(",")
    tuned = [s for s in seeds if s in TUNING_SEEDS]
    print(
        f"seeds {seeds} ({'TUNING seeds: not a hold-out result' if tuned else 'hold-out'}),"
        f" loops {loops}, {'quick' if args.quick else 'full'} runs, ambient only"
    )
    t0 = time.perf_counter()
    docs = {s: identify(s, args.cache_dir) for s in seeds}
    cases = [
        c
        for s in seeds
        for lp in loops
        for c in case_plan(
            s, lp, quick=args.quick, statistic=args.statistic, drift_onset_s=args.drift_onset
        )
        if args.only in (None, c.kind)
    ]
    total_h = sum(c.duration_s for c in cases) / 3600
    print(f"{len(cases)} sessions, {total_h:.1f} h of data, {args.jobs} at a time")
    results: dict[tuple[int, str], dict[str, dict[str, Any]]] = {}
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futs = [(c, pool.submit(run_case, c, docs[c.seed])) for c in cases]
        for i, (c, fut) in enumerate(futs):
            r = fut.result()
            results.setdefault((c.seed, c.loops), {})[c.kind] = r
            print(
                f"  [{i + 1}/{len(cases)}] seed {c.seed} {c.loops} {c.kind} "
                f"{c.duration_s / 3600:.1f} h: {r['summary']}  ({time.perf_counter() - t0:.0f} s)",
                flush=True,
            )
    _print_table(results, args.only)
    th = Thresholds(reference_period_s=Settings().reference_period_s)
    # the IP's window (the longest; k = 0.5 for any unit over half the design shift) and
    # the shortest (a chain mode with a 0.33 % unit: k = 1.5)
    for w, k in ((900.0, 0.5), (120.0, 1.5)):
        print(_arl_statement(th, w, k))
    print(
        f"onset of every change at {T_ON:.0f} s; delays from the onset; bound: {bound_delay.__doc__.splitlines()[0]}"
    )
    return 0


def _print_table(
    results: dict[tuple[int, str], dict[str, dict[str, Any]]], only: str | None
) -> None:
    head = [
        "seed",
        "loops",
        "IP drift: delay (bound)",
        "chain +1 % step",
        "FA stat/other",
        "scatter/bound",
        "",
    ]
    rows = []
    all_ok = True
    for (seed, loops), res in sorted(results.items()):
        if only is not None:
            print(f"seed {seed} {loops}: {res}")
            continue
        row, ok = _row(seed, loops, res)
        rows.append(row)
        all_ok &= ok
    if not rows:
        return
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    print()
    for r in [head, *rows]:
        print(" | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
    for (seed, loops), res in sorted(results.items()):
        stepped = res["step"]["stepped"]
        for m in [*res["drift"]["drifting"], *([stepped] if stepped else [])]:
            if not m["tracked"]:
                print(f"  untracked: seed {seed} {loops} {m['name']}: {m['why']}")
    print(
        f"\nfloors: IP drift open <= 45 min, closed <= 3 h; chain step <= 10 min; 0 false "
        f"alarms; scatter <= 1.5 bound: {'PASS' if all_ok else 'FAIL'}"
    )


if __name__ == "__main__":
    raise SystemExit(main())
