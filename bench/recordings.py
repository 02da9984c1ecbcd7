"""Reading a whole recording into arrays: modescope's reader against the plain way.

The plain way is what one writes with the ``mcap`` package alone: its reader's
``iter_messages()`` and one ``json.loads`` per message, appending to lists, then arrays.
Ours is ``open_recording(path).read(signals)``. Both run on the same file in one process,
interleaved, several times; the median of each is reported with the ratio (floor 4x).

    .venv/bin/python bench/recordings.py [--duration-s 1800] [--repeats 5]

Also reported: writing speed, and a simulated demo set (``write_demo``) end to end.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

# This file is called recordings.py: keep its own folder off the path so that
# `import recordings` finds the package, not this script.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
from mcap.reader import make_reader  # noqa: E402

from recordings import RecordingWriter, open_recording, write_demo  # noqa: E402

SIGNALS = ["xCorr", "zCorr", "tyCorr", "xLvdt", "zLvdt", "tyLvdt"]
FLOOR = 4.0


def plain_read(path: Path) -> np.ndarray:
    cols: dict[str, list[float]] = {s: [] for s in SIGNALS}
    with path.open("rb") as f:
        for _, _channel, message in make_reader(f).iter_messages():
            body = json.loads(message.data)
            for k, v in body.items():
                if k in cols:
                    cols[k].append(v)
    return np.array([cols[s] for s in SIGNALS], dtype=np.float64)


def ours_read(path: Path) -> np.ndarray:
    _, data = open_recording(path).read(SIGNALS)
    return data


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration-s", type=float, default=1800.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--demo", action="store_true", help="also time write_demo (about a minute)")
    args = ap.parse_args()
    fs = 50.0
    n = round(args.duration_s * fs)
    rng = np.random.default_rng(0)
    sig = {s: rng.standard_normal(n) * 10.0 ** rng.uniform(-7, -3) for s in SIGNALS}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        t0 = time.perf_counter()
        with RecordingWriter(path, suspension="WE", sample_rate_hz=fs, chunk_duration_s=1.0) as w:
            w.write_block(1_767_225_600_000_000_000, sig)
        t_write = time.perf_counter() - t0
        n_msg = 2 * n
        print(
            f"recording: {args.duration_s:g} s at {fs:g} Hz, 2 topics x 3 fields = {n_msg} messages, "
            f"{path.stat().st_size / 1e6:.1f} MB, 1 s chunks"
        )
        print(f"write: {t_write:.2f} s = {n_msg / t_write:,.0f} messages/s")
        ref = np.array([sig[s] for s in SIGNALS])
        assert np.array_equal(plain_read(path), ref)
        assert np.array_equal(ours_read(path), ref)
        times: dict[str, list[float]] = {"plain": [], "ours": []}
        for _ in range(args.repeats):
            for name, fn in (("plain", plain_read), ("ours", ours_read)):
                t0 = time.perf_counter()
                fn(path)
                times[name].append(time.perf_counter() - t0)
        med = {k: statistics.median(v) for k, v in times.items()}
        print()
        print("| reader | median s (runs) | messages/s | ratio |")
        print("|---|---|---|---|")
        for k, label in (
            ("plain", "mcap iter_messages + json.loads"),
            ("ours", "modescope Recording.read"),
        ):
            print(
                f"| {label} | {med[k]:.3f} ({args.repeats}) | {n_msg / med[k]:,.0f} | "
                f"{med['plain'] / med[k]:.2f}x |"
            )
        ratio = med["plain"] / med["ours"]
        print(
            f"\nratio ours / plain: {ratio:.2f}x (floor {FLOOR:g}x) -> {'PASS' if ratio >= FLOOR else 'BELOW FLOOR'}"
        )
        if args.demo:
            t0 = time.perf_counter()
            demo = write_demo(Path(tmp) / "demo")
            dt = time.perf_counter() - t0
            size = sum(p.stat().st_size for p in demo.all_recordings()) / 1e6
            print(f"write_demo: {dt:.1f} s for 3 x 1800 s + 7200 s ({size:.0f} MB)")
    return 0 if ratio >= FLOOR else 1


if __name__ == "__main__":
    sys.exit(main())
