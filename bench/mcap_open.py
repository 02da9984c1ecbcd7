"""Opening an MCAP without Statistics: the indexes give the counts, no chunk is opened.

Three files of the same recording, written by the official ``mcap`` writer with zstd
chunks: with Statistics (the anchor: counts from the summary), without Statistics
(counts from the Message Indexes the Chunk Indexes point to), and without Statistics or
Message Indexes (the counts are only inside the compressed chunks: every chunk is
decompressed at open, which is what a file without Statistics cost before). The opens
run interleaved in one process; medians and ratios to the anchor are printed.

    .venv/bin/python bench/mcap_open.py [--duration-s 1800] [--repeats 7]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

# bench/recordings.py would shadow the package: keep this folder off the path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
import orjson  # noqa: E402
from mcap.writer import CompressionType, IndexType, Writer  # noqa: E402

from recordings import open_recording  # noqa: E402
from recordings.schema import SESSION_METADATA, TOPICS, schema_bytes, signal_schema  # noqa: E402

FS = 50.0
T0_NS = 1_767_225_600_000_000_000


def write(path: Path, n: int, *, use_statistics: bool, index_types: IndexType) -> None:
    rng = np.random.default_rng(0)
    with path.open("wb") as f:
        w = Writer(
            f,
            compression=CompressionType.ZSTD,
            use_statistics=use_statistics,
            index_types=index_types,
        )
        w.start(profile="", library="bench")
        w.add_metadata(SESSION_METADATA, {"suspension": "WE", "sample_rate_hz": "50"})
        chans = []
        for tl in TOPICS[:2]:
            sid = w.register_schema(tl.schema_name, "jsonschema", schema_bytes(signal_schema(tl)))
            chans.append((w.register_channel(tl.topic("WE"), "json", sid), tl.fields))
        for i in range(n):
            t = T0_NS + round(i * 1e9 / FS)
            for ch, fields in chans:
                body = {"timestamp": {"sec": t // 10**9, "nsec": t % 10**9}}
                body.update({k: float(rng.standard_normal()) for k in fields})
                w.add_message(ch, t, orjson.dumps(body), t, i)
        w.finish()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration-s", type=float, default=1800.0)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    n = round(args.duration_s * FS)
    files = {  # label: (use_statistics, index_types)
        "statistics (anchor)": (True, IndexType.ALL),
        "no statistics, message indexes": (False, IndexType.ALL),
        "no statistics, no message indexes": (False, IndexType.ALL & ~IndexType.MESSAGE),
    }
    with tempfile.TemporaryDirectory() as tmp:
        paths = {}
        for k, (label, (stats, index_types)) in enumerate(files.items()):
            paths[label] = Path(tmp) / f"f{k}.mcap"
            write(paths[label], n, use_statistics=stats, index_types=index_types)
        counts = {label: open_recording(p).message_count for label, p in paths.items()}
        assert set(counts.values()) == {2 * n}, counts
        size = paths["statistics (anchor)"].stat().st_size / 1e6
        print(
            f"recording: {args.duration_s:g} s at {FS:g} Hz, {2 * n} messages, zstd, {size:.1f} MB"
        )
        times: dict[str, list[float]] = {label: [] for label in paths}
        for _ in range(args.repeats):
            for label, p in paths.items():
                t0 = time.perf_counter()
                open_recording(p)
                times[label].append(time.perf_counter() - t0)
        med = {k: statistics.median(v) for k, v in times.items()}
        anchor = med["statistics (anchor)"]
        print("\n| file | open, median ms (runs) | ratio to anchor |")
        print("|---|---|---|")
        for label, t in med.items():
            print(f"| {label} | {t * 1e3:.2f} ({args.repeats}) | {t / anchor:.2f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
