"""`modescope import` of GWF frame files against its two floors, side by side in one run.

Writes ``--minutes`` of the six contract channels (coils at 100 Hz, LVDTs at 500 Hz) as
one GWF file per minute with gwpy, then times:

- anchor ``read``: gwpy's ``TimeSeriesDict.read`` of every file (LALFrame), nothing else;
- anchor ``write``: ``RecordingWriter`` writing the same 50 Hz samples from memory;
- ``import``: ``import_archive`` from the files to a recording (read, join, decimate,
  align, write).

Run by hand: ``.venv/bin/python bench/import_frames.py [--minutes 10]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

# bench/recordings.py would shadow the package: keep this folder off the path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from recordings import RecordingWriter, import_archive  # noqa: E402
from recordings.importers import channel_map_from_pattern  # noqa: E402

T0 = 1_400_000_000


def _write_sources(d: Path, minutes: int) -> list[Path]:
    from gwpy.timeseries import TimeSeries, TimeSeriesDict

    cmap = channel_map_from_pattern("WE")
    rng = np.random.default_rng(0)
    paths = []
    for m in range(minutes):
        tsd = TimeSeriesDict()
        for sig, ch in cmap.items():
            fs = 100 if sig.endswith("Corr") else 500
            x = rng.standard_normal(60 * fs)
            tsd[ch] = TimeSeries(x, t0=T0 + 60 * m, sample_rate=fs, name=ch, channel=ch)
        p = d / f"V-WE-{T0 + 60 * m}-60.gwf"
        tsd.write(str(p), format="gwf", backend="lalframe")
        paths.append(p)
    return paths


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=int, default=10)
    args = ap.parse_args()
    from gwpy.timeseries import TimeSeriesDict

    cmap = channel_map_from_pattern("WE")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        paths = _write_sources(d, args.minutes)
        t = time.perf_counter()
        for p in paths:
            TimeSeriesDict.read(str(p), list(cmap.values()), format="gwf", backend="lalframe")
        t_read = time.perf_counter() - t

        n = args.minutes * 60 * 50
        block = {s: np.random.default_rng(1).standard_normal(n) for s in cmap}
        t = time.perf_counter()
        with RecordingWriter(d / "anchor.mcap", suspension="WE", sample_rate_hz=50) as w:
            for lo in range(0, n, 3000):
                w.write_block(
                    10**18 + lo * 20_000_000, {k: v[lo : lo + 3000] for k, v in block.items()}
                )
        t_write = time.perf_counter() - t

        t = time.perf_counter()
        r = import_archive(paths, d / "rec.mcap", suspension="WE", sample_rate_hz=50)
        t_import = time.perf_counter() - t

    print(f"{args.minutes} min of 6 channels (100/500 Hz) -> {r.samples} samples at 50 Hz")
    print(f"{'step':<10} {'s':>8} {'x (read + write)':>18}")
    floor = t_read + t_write
    for name, v in (("read", t_read), ("write", t_write), ("import", t_import)):
        print(f"{name:<10} {v:8.2f} {v / floor:18.2f}")


if __name__ == "__main__":
    main()
