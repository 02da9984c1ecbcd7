"""Issue 10's rule, measured: every benchmark before and after the redesign, side by side.

"Before" is the last commit before the one-path-per-job redesign started (``BEFORE``: the
parent of the issue-10 work on main, where the observer, sim, mcap, frames, server and
front-end branches of the redesign forked; ``git log --first-parent`` shows the first
redesign commit, the kalman.py split, right after it). It is checked out into a temporary
``git worktree`` under the system's temporary folder and removed afterwards. "After" is this
checkout's working tree.

Each benchmark that exists in both trees (``bench/identify.py``, ``observer.py``,
``recordings.py``, ``server.py`` replay and fan-out) runs as each tree's own script with
that tree's code (``PYTHONPATH`` to the tree, this venv's python), before and after
interleaved: round k runs before-then-after for odd k and after-then-before for even k, so a
load change on the shared machine falls on both sides. Each figure is the median over the
rounds. Options are the quickest honest ones: identify without the anchors (``--quick``, ours
on the three experiments, order 30 and order=None, and the merged model), the observer
without the subprocess anchors (the in-process ones stay: ours over ``scipy.signal.dlsim``
is a ratio the host's load does not move), a 600 s recording, the demo's 2-hour replay and a
20 s fan-out of 50 clients. A benchmark a tree cannot run is said so in the table.
``bench/server.py`` is the same file in both trees but for this tree's client timeout (the
fan-out's session start took longer than httpx's 5 s default under load, in both trees), so
this tree's copy runs in both (``Bench.this_script``); it imports the tree it sits in.

Then the module sizes of each tree: per package, the modules, how many are over 400
lines, the largest, and the total lines.

Usage::

    .venv/bin/python bench/house.py [--rounds 2] [--only identify,observer,...]
        [--before REV] [--demo-dir DIR] [--data DIR]

``--demo-dir`` reuses a data folder where the demo was built (``modescope serve``); without
it the demo is built once, with this tree's code, into a temporary folder (minutes). The
same recording and model then serve both trees. ``--data`` keeps identify's generated
experiments.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
#: 758e916 "README: warming-up rows after a seek, ...": main just before dafb461, the
#: kalman.py split that opened issue 10 (every redesign branch forked here).
BEFORE = "758e916"
PACKAGES = ("observer", "recordings", "server", "frontend/js")
BIG = 400

Figures = dict[str, tuple[float, str]]  # name -> (value, "lower" | "higher" | "same")


@dataclass(frozen=True)
class Bench:
    """One benchmark: its script, its arguments (``{out}``, ``{demo}``, ``{data}``, ``{shared}``
    are filled in) and the parser of what it printed or wrote."""

    name: str
    script: str
    args: tuple[str, ...]
    parse: Callable[[str, Path], Figures]
    #: Run this tree's copy of the script in both trees (each still imports its own tree's
    #: code): for a script that is the same in both but for a fix of the bench itself.
    this_script: bool = False


# --------------------------------------------------------------------------- parsers


def _identify(stdout: str, out: Path) -> Figures:
    figs: Figures = {}
    for r in json.loads(out.read_text()):
        label = r["label"].replace("modescope n4sid", "n4sid").replace(" (50 Hz)", "")
        tag = f"{label} [{r.get('exp', 'merged')}]"
        if "time_median_s" in r:
            figs[f"identify {tag}: time s"] = (float(r["time_median_s"]), "lower")
        if r.get("cpu_median_s") is not None:
            figs[f"identify {tag}: CPU s"] = (float(r["cpu_median_s"]), "lower")
        if "score" in r:
            figs[f"identify {tag}: modes found"] = (
                float(r["score"]["n_found_1pct_30pct"]),
                "higher",
            )
    return figs


def _observer(stdout: str, out: Path) -> Figures:
    rows: dict[str, Any] = json.loads(out.read_text())
    figs: Figures = {}
    for name in ("ours_batch", "ours_batch_1w", "ours_batch_out", "ours_stream_1s"):
        sps = rows.get(name, {}).get("samples_per_s")
        if isinstance(sps, float):
            figs[f"observer {name}: M samples/s"] = (sps / 1e6, "higher")
    dlsim = rows.get("scipy_dlsim", {}).get("samples_per_s")
    ours = rows.get("ours_batch", {}).get("samples_per_s")
    if isinstance(dlsim, float) and isinstance(ours, float):
        figs["observer ours_batch / scipy dlsim (same process)"] = (ours / dlsim, "higher")
    err = rows.get("ours_batch", {}).get("max_rel_err")
    if isinstance(err, float):
        figs["observer ours_batch: max rel err"] = (err, "lower")
    return figs


def _grab(pattern: str, text: str) -> float | None:
    m = re.search(pattern, text)
    return float(m.group(1).replace(",", "")) if m else None


def _recordings(stdout: str, out: Path) -> Figures:
    found = {
        "recordings read (Recording.read): s": (
            r"\| modescope Recording\.read \| ([\d.]+)",
            "lower",
        ),
        "recordings read ours / plain mcap": (r"ratio ours / plain: ([\d.]+)x", "higher"),
        "recordings write: messages/s": (r"write: [\d.]+ s = ([\d,]+) messages/s", "higher"),
    }
    return _found(found, stdout)


def _replay(stdout: str, out: Path) -> Figures:
    found = {
        "server replay 2 h at speed 0: wall s": (r"at speed 0: ([\d.]+) s wall", "lower"),
        "server replay: worker start s": (r"\(worker start ([\d.]+) s\)", "lower"),
        "server replay: alarms fired": (r"alarms, (\d+) fired", "same"),
    }
    return _found(found, stdout)


def _fanout(stdout: str, out: Path) -> Figures:
    found = {
        "server fan-out: clients with every frame": (r"every frame: (\d+)/", "higher"),
        "server fan-out: median latency ms": (r"median (\d+) ms, p95", "lower"),
        "server fan-out: p95 latency ms": (r"p95 (\d+) ms, max", "lower"),
        "server fan-out: frames in the common window": (r"(\d+) frames in the common", "same"),
    }
    return _found(found, stdout)


def _found(patterns: dict[str, tuple[str, str]], text: str) -> Figures:
    figs: Figures = {}
    for name, (pattern, better) in patterns.items():
        v = _grab(pattern, text)
        if v is not None:
            figs[name] = (v, better)
    return figs


BENCHES = (
    Bench(
        "identify",
        "bench/identify.py",
        ("--quick", "--reps", "1", "--data", "{data}", "--shared", "{shared}", "--json", "{out}"),
        _identify,
    ),
    Bench(
        "observer",
        "bench/observer.py",
        ("--reps", "3", "--no-anchors", "--json", "{out}"),
        _observer,
    ),
    Bench(
        "recordings", "bench/recordings.py", ("--duration-s", "600", "--repeats", "3"), _recordings
    ),
    Bench("replay", "bench/server.py", ("--only", "replay", "--data-dir", "{demo}"), _replay, True),
    Bench(
        "fanout",
        "bench/server.py",
        ("--only", "fanout", "--data-dir", "{demo}", "--fanout-s", "20"),
        _fanout,
        True,  # the before tree's copy lacks the client timeout a loaded machine needs
    ),
)


# --------------------------------------------------------------------------- running


def _env(tree: Path) -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1")


def check_imports(tree: Path) -> None:
    """Fail unless this python, with ``PYTHONPATH`` to ``tree``, imports that tree's packages."""
    code = "import observer, recordings, server; print(observer.__file__, recordings.__file__)"
    p = subprocess.run(
        [sys.executable, "-c", code], cwd=tree, env=_env(tree), capture_output=True, text=True
    )
    paths = [Path(x).resolve() for x in p.stdout.split()]
    if p.returncode or not paths or not all(x.is_relative_to(tree.resolve()) for x in paths):
        sys.exit(f"{tree}: the packages import from {paths or p.stderr.strip()[-200:]}")


def run_bench(bench: Bench, tree: Path, fill: dict[str, str], scratch: Path) -> Figures | str:
    """Run one benchmark in ``tree``; its figures, or why it could not run."""
    script = tree / bench.script
    if bench.this_script and tree != ROOT:
        shutil.copy(ROOT / bench.script, script)
    if not script.exists():
        return f"cannot run: {bench.script} not in this tree"
    out = scratch / f"{bench.name}-{tree.name}.json"
    out.unlink(missing_ok=True)
    args = [a.format(out=out, **fill) for a in bench.args]
    p = subprocess.run(
        [sys.executable, str(script), *args],
        cwd=tree,
        env=_env(tree),
        capture_output=True,
        text=True,
    )
    try:
        figs = bench.parse(p.stdout, out)
    except (OSError, ValueError, KeyError) as exc:
        figs = {}
        why = f"{type(exc).__name__}: {exc}"
    else:
        why = ""
    if not figs:
        tail = (p.stderr.strip().splitlines() or p.stdout.strip().splitlines() or [why])[-1]
        return f"cannot run (exit {p.returncode}): {tail[:100]}"
    return figs


def _median(runs: list[Figures | str]) -> dict[str, tuple[float, str]] | str:
    good = [r for r in runs if isinstance(r, dict)]
    if not good:
        return str(runs[0])
    names = dict.fromkeys(n for r in good for n in r)
    return {
        n: (
            statistics.median(r[n][0] for r in good if n in r),
            next(r[n][1] for r in good if n in r),
        )
        for n in names
    }


def _fmt(v: float) -> str:
    if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e6):
        return f"{v:.3g}"
    return f"{v:,.3f}".rstrip("0").rstrip(".") if abs(v) < 100 else f"{v:,.0f}"


def print_table(results: dict[str, dict[str, list[Figures | str]]]) -> None:
    print("\n| figure | before | after | after/before | better when |\n|---|---|---|---|---|")
    for name, sides in results.items():
        before, after = _median(sides["before"]), _median(sides["after"])
        if isinstance(before, str) or isinstance(after, str):
            b = before if isinstance(before, str) else "ran"
            a = after if isinstance(after, str) else "ran"
            print(f"| {name} | {b} | {a} | - | - |")
            continue
        for fig in dict.fromkeys([*before, *after]):
            bv, av = before.get(fig), after.get(fig)
            better = (bv or av or (0.0, "-"))[1]
            ratio = f"{av[0] / bv[0]:.2f}" if bv and av and bv[0] else "-"
            print(
                f"| {fig} | {_fmt(bv[0]) if bv else 'absent'} | {_fmt(av[0]) if av else 'absent'} "
                f"| {ratio} | {better} |"
            )


# --------------------------------------------------------------------------- module sizes


def module_sizes(tree: Path) -> dict[str, dict[str, Any]]:
    """Per package: modules, modules over 400 lines, the largest, total lines."""
    out: dict[str, dict[str, Any]] = {}
    for pkg in PACKAGES:
        suffix = "*.js" if pkg.startswith("frontend") else "*.py"
        files = sorted((tree / pkg).rglob(suffix))
        sizes = {f.relative_to(tree).as_posix(): len(f.read_text().splitlines()) for f in files}
        largest = max(sizes.items(), key=lambda kv: kv[1], default=("-", 0))
        out[pkg] = {
            "modules": len(sizes),
            "over": sorted((n for n, s in sizes.items() if s > BIG), key=lambda n: -sizes[n]),
            "largest": largest,
            "total": sum(sizes.values()),
        }
    return out


def print_sizes(before: dict[str, dict[str, Any]], after: dict[str, dict[str, Any]]) -> None:
    print(
        f"\n| package | modules before / after | over {BIG} lines before / after "
        "| largest before | largest after | total lines before / after |\n|---|---|---|---|---|---|"
    )
    for pkg in PACKAGES:
        b, a = before[pkg], after[pkg]
        print(
            f"| {pkg} | {b['modules']} / {a['modules']} | {len(b['over'])} / {len(a['over'])} "
            f"| {b['largest'][0]} ({b['largest'][1]}) | {a['largest'][0]} ({a['largest'][1]}) "
            f"| {b['total']:,} / {a['total']:,} |"
        )
    for side, sizes in (("before", before), ("after", after)):
        over = [n for pkg in PACKAGES for n in sizes[pkg]["over"]]
        print(f"over {BIG} lines {side}: {', '.join(over) or 'none'}")


# --------------------------------------------------------------------------- main


def _build_demo(data_dir: Path) -> None:
    sys.path.insert(0, str(ROOT))
    from server.services.hub import Hub
    from server.settings import Settings

    async def build() -> None:
        hub = Hub(Settings(data_dir=data_dir, demo=False))
        await hub.demo.ensure_built()

    print(f"building the demo in {data_dir} with this tree's code (minutes)", flush=True)
    asyncio.run(build())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default=BEFORE, help="the commit before the redesign")
    ap.add_argument("--rounds", type=int, default=2, help="before/after pairs per benchmark")
    ap.add_argument("--only", default=",".join(b.name for b in BENCHES))
    ap.add_argument("--demo-dir", type=Path, default=None)
    ap.add_argument("--data", type=Path, default=None, help="identify's experiments")
    args = ap.parse_args()
    chosen = [b for b in BENCHES if b.name in args.only.split(",")]
    scratch = Path(tempfile.mkdtemp(prefix="modescope-house-"))
    before_tree = scratch / "before"
    subprocess.run(
        [
            "git",
            "-C",
            str(ROOT),
            "worktree",
            "add",
            "--detach",
            "--quiet",
            str(before_tree),
            args.before,
        ],
        check=True,
    )
    try:
        demo = args.demo_dir
        if demo is None and any("{demo}" in a for b in chosen for a in b.args):
            demo = scratch / "demo"
            _build_demo(demo)
        fill = {
            "demo": str(demo),
            "data": str((args.data or scratch / "benchdata").resolve()),
            "shared": str((ROOT.parent / "shared" / "bench").resolve()),
        }
        rev = subprocess.run(
            ["git", "-C", str(before_tree), "log", "-1", "--format=%h %s"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        print(f"before: {rev[:100]}\nafter: this working tree ({ROOT.name})", flush=True)
        for tree in (before_tree, ROOT):
            check_imports(tree)
        results: dict[str, dict[str, list[Figures | str]]] = {}
        for bench in chosen:
            sides: dict[str, list[Figures | str]] = {"before": [], "after": []}
            for k in range(args.rounds):
                order = [("before", before_tree), ("after", ROOT)]
                for side, tree in order if k % 2 == 0 else order[::-1]:
                    print(f"{bench.name}: round {k + 1}, {side}", flush=True)
                    sides[side].append(run_bench(bench, tree, fill, scratch))
            results[bench.name] = sides
        print_table(results)
        print_sizes(module_sizes(before_tree), module_sizes(ROOT))
    finally:
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(before_tree)], check=False
        )
        shutil.rmtree(scratch, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
