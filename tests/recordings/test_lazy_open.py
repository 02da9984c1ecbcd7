"""Opening a file without Statistics decompresses no chunk when its indexes give the counts.

The official writer with ``use_statistics=False`` leaves Chunk and Message Indexes in the
summary; counts, time span and per-channel counts must then come from those indexes (the
oracle: the same file written with Statistics), and no chunk may be decompressed at open.
Without Message Indexes the chunks hold the counts alone: then they are opened.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.writer import CompressionType, IndexType
from rec_helpers import SIGNALS, make_signals
from test_official_writer import write_official

from recordings import _mcap, open_recording
from recordings.errors import CorruptRecordingError

N = 400


@pytest.fixture
def decompressed(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Offsets of the chunks decompressed (``_mcap.chunk_data`` calls)."""
    seen: list[int] = []
    real = _mcap.chunk_data

    def spy(buf: Any, path: str, ref: _mcap.ChunkRef) -> bytes:
        seen.append(ref.offset)
        return real(buf, path, ref)

    monkeypatch.setattr(_mcap, "chunk_data", spy)
    return seen


def _write(path: Path, compression: CompressionType, *, statistics: bool, index: IndexType) -> None:
    write_official(
        path,
        make_signals(N, seed=5),
        compression=compression,
        use_statistics=statistics,
        index_types=index,
        repeat_channels=True,
        repeat_schemas=True,
    )


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4])
def test_counts_come_from_the_indexes_without_opening_a_chunk(
    tmp_path: Path, compression: CompressionType, decompressed: list[int]
) -> None:
    with_st, without = tmp_path / "st.mcap", tmp_path / "no-st.mcap"
    _write(with_st, compression, statistics=True, index=IndexType.ALL)
    _write(without, compression, statistics=False, index=IndexType.ALL)
    want = open_recording(with_st)
    decompressed.clear()
    got = open_recording(without)
    assert decompressed == []  # nothing decompressed at open
    assert got.message_count == want.message_count == 2 * N
    assert (got.start_ns, got.end_ns) == (want.start_ns, want.end_ns)
    assert got.duration_s == want.duration_s
    assert got.signals == want.signals
    # and the data read back as from the file with Statistics
    t, y = got.read(SIGNALS)
    decompressed.clear()
    t0, y0 = want.read(SIGNALS)
    assert decompressed  # the chunks are opened when read, not before
    np.testing.assert_array_equal(t, t0)
    np.testing.assert_array_equal(y, y0)
    assert got.check() is None


def test_without_message_indexes_the_chunks_are_opened(
    tmp_path: Path, decompressed: list[int]
) -> None:
    path = tmp_path / "no-mi.mcap"
    _write(path, CompressionType.ZSTD, statistics=False, index=IndexType.CHUNK)
    rec = open_recording(path)
    assert decompressed  # the only place the counts are
    assert rec.message_count == 2 * N
    assert rec.check() is None


def test_a_message_index_of_another_channel_is_damage(tmp_path: Path) -> None:
    path = tmp_path / "bad-mi.mcap"
    _write(path, CompressionType.ZSTD, statistics=False, index=IndexType.ALL)
    data = bytearray(path.read_bytes())
    # the first Message Index record (opcode 0x07) after the first chunk: change its channel
    pos = data.index(bytes([_mcap.OP_CHUNK]), 8)
    while data[pos] != _mcap.OP_MESSAGE_INDEX:
        pos += 9 + int.from_bytes(data[pos + 1 : pos + 9], "little")
    data[pos + 9] ^= 0x7F
    path.write_bytes(bytes(data))
    with pytest.raises(CorruptRecordingError, match=rf"Message Index of channel .* at byte {pos}$"):
        open_recording(path)
