"""Ambient tracking scatter against the physics bound, on hold-out members of the plant family.

Run by hand (not a test)::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/tracking.py --hours 2 --modes 0,1,2
    .venv/bin/python bench/tracking.py --seeds 0 --variation 0 --hours 4   # a tuning plant
    .venv/bin/python bench/tracking.py --seeds 201,202 --hours 4            # tuning members
    git archive c80930f | tar -x -C /tmp/old-track      # the tracker before issue 11
    .venv/bin/python bench/tracking.py --old-tree /tmp/old-track             # side by side

For each hold-out plant seed (:data:`HOLD_OUT`, ``variation=1``: never looked at while the
tracker was tuned; the tuning used the nominal plant, seed 0 with ``variation=0``, the
family members 201 and 202, and the single-mode simulations of
``tests/observer/test_tracking.py``) and each loop condition
(open; closed: the IP's damping loops, corrections as the coil signals), ambient only (no
calibration drive), it simulates ``--hours`` of data and runs the new and the old
``track_modes`` side by side in one run, on the same windows: each mode's window is the
server's (100 periods, 120 to 1800 s), windows step by half a window. The reference model
is the plant's own (``modal_form`` of the truth, open loop): frequencies, damping ratios,
output shapes, as a perfectly identified model would give. Both trackers get the
recorded corrections as ``u``, as the server hands them over.

Per tracked mode it prints ``scatter / bound`` (the standard deviation of the window
estimates over ``f sqrt(zeta / (2 pi f T))``, zeta the damping as operated, f and zeta from
the simulator's truth), the bias (median estimate against the operated frequency, %), and
the modes a tracker returned no estimate for in more than half the windows, with the
reason the new tracker gives.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from observer import modal_form, track_modes
from recordings.sim import closed_loop_modes, damping_loops, simulate_ambient, superattenuator_plant

#: Plant seeds (``variation=1``) that no tuning looked at.
HOLD_OUT = (301, 302, 303, 304, 305)


def load_old(tree: Path) -> Callable[..., Any]:
    """Import ``track_modes`` of an older tree's ``observer`` package as ``old_observer``."""
    spec = importlib.util.spec_from_file_location(
        "old_observer", tree / "observer" / "__init__.py", submodule_search_locations=[]
    )
    if spec is None or spec.loader is None:
        raise SystemExit(f"no observer package under {tree}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["old_observer"] = mod
    spec.loader.exec_module(mod)
    fn: Callable[..., Any] = mod.track_modes
    return fn


def run(
    seed: int,
    loops: str,
    hours: float,
    modes: list[int],
    old: Callable[..., Any] | None,
    variation: float = 1.0,
) -> list[str]:
    plant = superattenuator_plant(seed, variation=variation)
    mm = modal_form(plant.state_space())
    f_ref = np.array([m.frequency_hz for m in mm.modes])
    z_ref = np.array([m.damping_ratio for m in mm.modes])
    S = np.array([m.shape for m in mm.modes])
    sim = simulate_ambient(plant, hours * 3600, seed=seed + 1000, loops=loops)
    fs = sim.sample_rate_hz
    op = (
        closed_loop_modes(plant, damping_loops(plant))
        if loops == "closed"
        else [(m.frequency_hz, m.damping_ratio) for m in plant.modes]
    )
    lines = []
    for i in modes:
        win = min(1800.0, max(120.0, 100.0 / f_ref[i]))
        n = int(win * fs)
        f_op, z_op = op[i]
        bound = math.sqrt(z_op / (2 * math.pi * f_op * win))
        cells = []
        why = ""
        for name, fn in (("new", track_modes), ("old", old)):
            if fn is None:
                continue
            est = [
                fn(
                    sim.y[:, a : a + n], fs, f_ref, z_ref, shapes=S, only=[i], u=sim.u[:, a : a + n]
                )[0]
                for a in range(0, sim.y.shape[1] - n + 1, n // 2)
            ]
            f = np.array([e.frequency_hz for e in est])
            ok = np.isfinite(f)
            if name == "new":
                reasons = sorted({e.reason for e in est if not e.valid})
                why = reasons[0] if reasons else ""
            if ok.sum() < max(3, len(f) // 2):
                cells.append(f"{name}: untracked ({ok.sum()}/{len(f)})")
                continue
            rel = f[ok] / f_op - 1
            cells.append(
                f"{name}: {rel.std(ddof=1) / bound:5.2f} x bound, bias {100 * np.median(rel):+5.2f} %"
                f" ({est[0].method}, {ok.sum()}/{len(f)})"
            )
        line = f"  {plant.modes[i].name:10s} {f_op:.4f} Hz Q {1 / (2 * z_op):5.1f} " + " | ".join(
            cells
        )
        if why and "untracked" in cells[0]:
            line += f"\n      new tracker's reason: {why}"
        print(line, flush=True)
        lines.append(line)
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--old-tree", type=Path, default=None, help="an older tree to compare with")
    ap.add_argument("--hours", type=float, default=4.0)
    ap.add_argument("--modes", default="0,1,2,3,4", help="plant mode indices to track")
    ap.add_argument("--seeds", default=",".join(map(str, HOLD_OUT)), help="default: the hold-out")
    ap.add_argument("--variation", type=float, default=1.0, help="0: the seeds' nominal plants")
    ap.add_argument("--loops", default="open,closed")
    args = ap.parse_args()
    old = load_old(args.old_tree) if args.old_tree is not None else None
    modes = [int(v) for v in args.modes.split(",")]
    t0 = time.perf_counter()
    for seed in [int(v) for v in args.seeds.split(",")]:
        for loops in args.loops.split(","):
            print(f"seed {seed}, loops {loops}, {args.hours:g} h ambient", flush=True)
            run(seed, loops, args.hours, modes, old, args.variation)
    print(f"{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
