"""Recordings in the contract's layout written by the official ``mcap`` writer, every option.

Every combination of the writer's options (chunking; compression none, zstd, lz4;
statistics; each of the four index kinds; repeated schemas and channels; summary offsets;
summary and data CRCs) gives a file that reads back exactly: the same samples, times,
session metadata and attachment, and a ``check()`` that finds it sound.
"""

from __future__ import annotations

import itertools
from functools import reduce
from operator import or_
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pytest
from mcap.writer import CompressionType, IndexType, Writer
from rec_helpers import SIGNALS, T0_NS, make_signals

from recordings import open_recording
from recordings.schema import SESSION_METADATA, TOPICS, schema_bytes, signal_schema

N = 24
FS = 50.0
INDEX_FLAGS = (IndexType.ATTACHMENT, IndexType.CHUNK, IndexType.MESSAGE, IndexType.METADATA)
MODEL = orjson.dumps({"format": "modescope.model/1", "name": "m"})


def _index_types(flags: tuple[IndexType, ...]) -> IndexType:
    return reduce(or_, flags) if flags else IndexType.NONE


def write_official(path: Path, sig: dict[str, np.ndarray], **options: Any) -> None:
    """Write ``sig`` (N samples) in the contract's layout with the official writer."""
    with path.open("wb") as f:
        w = Writer(f, chunk_size=512, **options)
        w.start(profile="", library="official")
        w.add_metadata(SESSION_METADATA, {"suspension": "WE", "sample_rate_hz": "50"})
        chans = []
        for tl in TOPICS[:2]:
            sid = w.register_schema(tl.schema_name, "jsonschema", schema_bytes(signal_schema(tl)))
            chans.append((w.register_channel(tl.topic("WE"), "json", sid), tl.fields))
        for i in range(len(sig["xCorr"])):
            t = T0_NS + round(i * 1e9 / FS)
            for ch, fields in chans:
                body = {"timestamp": {"sec": t // 10**9, "nsec": t % 10**9}}
                body.update({k: float(sig[k][i]) for k in fields})
                w.add_message(ch, t, orjson.dumps(body), t, i)
        w.add_attachment(T0_NS, T0_NS, "model.json", "application/json", MODEL)
        w.finish()


CHUNKING = [
    (False, CompressionType.NONE),
    (True, CompressionType.NONE),
    (True, CompressionType.ZSTD),
    (True, CompressionType.LZ4),
]


@pytest.mark.parametrize("statistics", [True, False], ids=["st", "no-st"])
@pytest.mark.parametrize(("chunking", "compression"), CHUNKING, ids=["flat", "none", "zstd", "lz4"])
def test_every_option_reads_back_exactly(
    tmp_path: Path, chunking: bool, compression: CompressionType, statistics: bool
) -> None:
    sig = make_signals(N, seed=3)
    t_expected = np.arange(N) / FS
    failures: list[str] = []
    n_files = 0
    path = tmp_path / "official.mcap"
    for n_flags, rch, rsh, offsets, crcs, data_crcs in itertools.product(
        range(16), *[(True, False)] * 5
    ):
        flags = tuple(f for k, f in enumerate(INDEX_FLAGS) if n_flags >> k & 1)
        options = {
            "use_chunking": chunking,
            "compression": compression,
            "use_statistics": statistics,
            "index_types": _index_types(flags),
            "repeat_channels": rch,
            "repeat_schemas": rsh,
            "use_summary_offsets": offsets,
            "enable_crcs": crcs,
            "enable_data_crcs": data_crcs,
        }
        write_official(path, sig, **options)
        n_files += 1
        rec = open_recording(path)
        t_s, data = rec.read(list(SIGNALS))
        got = {
            "signals": rec.signals == SIGNALS,
            "samples": data.shape == (6, N)
            and all(np.array_equal(data[i], sig[k]) for i, k in enumerate(SIGNALS)),
            "times": np.allclose(t_s, t_expected, atol=1e-9, rtol=0),
            "counts": rec.message_count == 2 * N,
            "span": (rec.start_ns, rec.end_ns) == (T0_NS, T0_NS + round((N - 1) * 1e9 / FS)),
            "session": rec.metadata == {"suspension": "WE", "sample_rate_hz": "50"},
            "attachment": rec.model_document() == orjson.loads(MODEL),
            "check": rec.check() is None,
        }
        bad = [k for k, ok in got.items() if not ok]
        if bad:
            failures.append(f"{options}: {', '.join(bad)} wrong")
    assert n_files == 16 * 32
    assert not failures, f"{len(failures)} of {n_files} files:\n" + "\n".join(failures[:10])


def test_lz4_chunks_are_lz4(tmp_path: Path) -> None:
    """The lz4 case above really holds lz4 chunks (not a writer quietly falling back)."""
    from mcap.reader import make_reader

    path = tmp_path / "lz4.mcap"
    write_official(path, make_signals(N), compression=CompressionType.LZ4)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert {ci.compression for ci in summary.chunk_indexes} == {"lz4"}
