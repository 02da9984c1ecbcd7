"""The GLR detector's thresholds: simulate them again and print the table beside the stored one.

Run by hand (not a test)::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/detection_glr.py [--days 30]

For each tabulated window (:data:`observer.changepoint.WINDOWS_S`, estimates every
``max(30 s, W / 10)``) it simulates the statistic on Gaussian estimates that overlap as the
tracker's do, for a tracker at the physics limit and at twice it, and prints the threshold
for 1 false alarm per mode per 30 days (:func:`observer.changepoint.glr_threshold`) beside
:data:`observer.changepoint.GLR_TABLE`, then the IP window's threshold with another seed's
noise (the Monte Carlo's own scatter) and its alarms counted on 60 fresh days.

``--sessions N`` then runs N stationary 24 h sessions through the real
:class:`AlarmEngine` with each frequency statistic, on estimates at the physics bound of the
tuning plant 201's IP-x (open and closed loop; 900 s windows every 90 s, overlapping as the
tracker's do), and counts the sessions with a false alarm: the CUSUM's calibration
assumes the reference period's median is the true mean, the GLR's includes its error.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from observer.changepoint import (
    GLR_TABLE,
    WINDOWS_S,
    _scan_series,
    glr_buffer_length,
    glr_threshold,
    pipeline_step,
)
from server.services.alarms import AlarmDB, AlarmEngine, Thresholds


def _fresh_alarms(window_s: float, h: float, days: float, seed: int) -> int:
    """Alarm episodes (upcrossings re-armed below h / 2) on fresh noise at the limit."""
    dt = pipeline_step(window_s)
    r = window_s / dt
    k = glr_buffer_length(r)
    rw = max(1, round(r))
    rng = np.random.default_rng(seed)
    w = rng.standard_normal(int(days * 86400 / dt) + k + rw - 1)
    x = np.convolve(w, np.ones(rw) / math.sqrt(rw), mode="valid")
    n, armed = 0, True
    for s in _scan_series(x, r, k, 1.0):
        if armed and s >= h:
            n, armed = n + 1, False
        elif s < 0.5 * h:
            armed = True
    return n


def _session_false_alarm(statistic: str, zeta: float, seed: int, db: AlarmDB) -> bool:
    """Whether 24 h of stationary estimates at the bound raise a frequency alarm."""
    f, w, dt = 0.0418, 900.0, 90.0
    rng = np.random.default_rng(seed)
    t = np.arange(w, 24 * 3600.0, dt)
    sig = math.sqrt(zeta / (2 * math.pi * f * w))
    noise = np.convolve(rng.standard_normal(t.size + 9), np.ones(10) / math.sqrt(10), "valid")
    th = Thresholds(reference_period_s=900.0, frequency_statistic=statistic)  # type: ignore[arg-type]
    eng = AlarmEngine(db, f"{statistic}-{zeta}-{seed}", th)
    for tk, rel in zip(t, noise * sig, strict=True):
        eng.observe_mode(float(tk), "m", 0, "frequency", f * (1 + rel), f, f * sig, w)
        eng.observe_mode(float(tk), "m", 0, "damping", zeta, 0.0219, 0.2 * zeta, w)
    return any(a.kind == "frequency" and a.fired_s is not None for a in eng.list())


def _sessions(n: int) -> None:
    with tempfile.TemporaryDirectory() as d:
        db = AlarmDB(Path(d) / "alarms.sqlite")
        for loops, zeta in (("open", 0.0219), ("closed", 0.0714)):
            for statistic in ("cusum", "glr"):
                k = sum(_session_false_alarm(statistic, zeta, 100 + s, db) for s in range(n))
                print(
                    f"{loops:6s} {statistic:5s}: {k} of {n} stationary 24 h sessions with a "
                    f"false alarm (calibrated: {n * 24 / 720:.2f} expected)",
                    flush=True,
                )
        db.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--days", type=float, default=30.0)
    ap.add_argument("--sessions", type=int, default=0, help="stationary 24 h engine sessions")
    args = ap.parse_args()
    for w in WINDOWS_S:
        t0 = time.perf_counter()
        dt = pipeline_step(w)
        h = glr_threshold(1 / 30, w / dt, dt, days=args.days)
        print(
            f"W {w:5.0f} s, step {dt:3.0f} s: simulated {h:.3f}, table {GLR_TABLE[w]:.2f}"
            f"  ({time.perf_counter() - t0:.1f} s)",
            flush=True,
        )
    h = GLR_TABLE[900.0]
    n = _fresh_alarms(900.0, h, 60.0, seed=7)
    print(f"W 900 s at the table's {h:.2f}: {n} alarms in 60 fresh days (calibrated: 2)")
    if args.sessions:
        _sessions(args.sessions)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
