"""Every kind of damage gives its documented error; salvage keeps what came before it."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer
from rec_helpers import SIGNALS, T0_NS, make_signals, write_recording
from test_official_writer import write_official

from recordings import (
    CorruptRecordingError,
    InvalidMessageError,
    NotARecordingError,
    RecordingError,
    SchemaMismatchError,
    TruncatedRecordingError,
    open_recording,
)


def _chunk_offsets(path: Path) -> list[int]:
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return sorted(ci.chunk_start_offset for ci in summary.chunk_indexes)


@pytest.fixture
def good(tmp_path: Path) -> tuple[Path, dict[str, np.ndarray], list[int]]:
    path = tmp_path / "good.mcap"
    sig = write_recording(path, 250)  # 5 chunks of 50 samples
    return path, sig, _chunk_offsets(path)


def _damaged(src: Path, tmp_path: Path, edit) -> Path:  # type: ignore[no-untyped-def]
    data = bytearray(src.read_bytes())
    data = edit(data)
    out = tmp_path / "damaged.mcap"
    out.write_bytes(bytes(data))
    return out


def _salvaged_prefix(path: Path, sig: dict[str, np.ndarray], n_expected: int) -> None:
    rec = open_recording(path, salvage=True)
    assert isinstance(rec.damage, RecordingError) or rec.damage is None
    _t_s, data = rec.read(list(SIGNALS))
    assert data.shape == (6, n_expected)
    for i, k in enumerate(SIGNALS):
        np.testing.assert_array_equal(data[i], sig[k][:n_expected])
    assert rec.damage is not None


def test_not_a_recording(tmp_path: Path) -> None:
    p = tmp_path / "x.mcap"
    p.write_bytes(b"PK\x03\x04 this is a zip file, not an MCAP recording")
    with pytest.raises(NotARecordingError, match=r"x\.mcap: not an MCAP file"):
        open_recording(p)
    p.write_bytes(b"")
    with pytest.raises(NotARecordingError):
        open_recording(p)


@pytest.mark.parametrize("chunk", [1, 2, 4])
def test_truncated_inside_a_chunk(good, tmp_path: Path, chunk: int) -> None:  # type: ignore[no-untyped-def]
    path, sig, offsets = good
    cut = offsets[chunk] + 40
    bad = _damaged(path, tmp_path, lambda d: d[:cut])
    with pytest.raises(TruncatedRecordingError, match=rf"ends at byte {cut}, inside a Chunk"):
        open_recording(bad)
    _salvaged_prefix(bad, sig, 50 * chunk)


def test_truncated_in_the_first_chunk_salvages_nothing(good, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path, _, offsets = good
    bad = _damaged(path, tmp_path, lambda d: d[: offsets[0] + 100])
    rec = open_recording(bad, salvage=True)
    assert rec.signals == ()
    assert rec.message_count == 0
    assert rec.metadata["suspension"] == "WE"  # the session record came before the damage
    assert isinstance(rec.damage, TruncatedRecordingError)


def test_truncated_between_records_and_in_the_summary(good, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path, sig, _ = good
    size = path.stat().st_size
    bad = _damaged(path, tmp_path, lambda d: d[: size - 30])  # footer gone, summary partly
    with pytest.raises(TruncatedRecordingError):
        open_recording(bad)
    rec = open_recording(bad, salvage=True)
    _, data = rec.read(list(SIGNALS))  # everything of the data section survived
    np.testing.assert_array_equal(data[3], sig["xLvdt"])
    bad = _damaged(path, tmp_path, lambda d: d[:5])
    with pytest.raises(TruncatedRecordingError, match="inside the MCAP magic"):
        open_recording(bad)


def test_bad_chunk_crc(good, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path, sig, offsets = good
    # chunk record: opcode, length, start, end, uncompressed size, then the CRC (u32)
    crc_at = offsets[3] + 9 + 24

    def edit(d: bytearray) -> bytearray:
        d[crc_at : crc_at + 4] = struct.pack("<I", struct.unpack_from("<I", d, crc_at)[0] ^ 1)
        return d

    bad = _damaged(path, tmp_path, edit)
    rec = open_recording(bad)  # the summary is sound; the damage is met when reading
    with pytest.raises(CorruptRecordingError, match=rf"chunk at byte {offsets[3]} fails its CRC"):
        rec.read("xLvdt")
    assert isinstance(rec.check(), CorruptRecordingError)
    _salvaged_prefix(bad, sig, 150)


def test_bad_compression(good, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path, sig, offsets = good
    start = offsets[1] + 9 + 8 + 8 + 8 + 4 + 4 + 4 + 8  # past the header: the zstd frame

    def edit(d: bytearray) -> bytearray:
        d[start : start + 16] = b"\xff" * 16
        return d

    bad = _damaged(path, tmp_path, edit)
    with pytest.raises(CorruptRecordingError, match=rf"chunk at byte {offsets[1]}"):
        open_recording(bad).read(list(SIGNALS))
    _salvaged_prefix(bad, sig, 50)


def test_bad_summary_crc_salvages_by_scanning(good, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path, sig, _ = good
    size = path.stat().st_size

    def edit(d: bytearray) -> bytearray:
        d[size - 8 - 4] ^= 0xFF  # the summary CRC in the footer
        return d

    bad = _damaged(path, tmp_path, edit)
    with pytest.raises(CorruptRecordingError, match="summary section fails its CRC"):
        open_recording(bad)
    rec = open_recording(bad, salvage=True)
    assert isinstance(rec.damage, CorruptRecordingError)
    _, data = rec.read(list(SIGNALS))
    np.testing.assert_array_equal(data[0], sig["xCorr"])


def _handmade(path: Path, bodies: list[bytes], per_chunk: int = 10) -> None:
    """A recording in the contract's layout whose message bodies are given verbatim."""
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("modescope.session", {"suspension": "WE", "sample_rate_hz": "10"})
        sid = w.register_schema("modescope.Lvdt", "jsonschema", b"{}")
        ch = w.register_channel("/WE/lvdt", "json", sid)
        for i, b in enumerate(bodies):
            t = T0_NS + i * 100_000_000
            w.add_message(ch, t, b, t, i)
            if (i + 1) % per_chunk == 0:
                w.flush()
        w.finish()


def _body(i: int, **override: object) -> bytes:
    import orjson

    fields: dict[str, object] = {"xLvdt": float(i), "zLvdt": -float(i), "tyLvdt": 0.5 * i}
    fields.update(override)
    t = T0_NS + i * 100_000_000
    return orjson.dumps({"timestamp": {"sec": t // 10**9, "nsec": t % 10**9}, **fields})


def test_invalid_json_names_topic_and_time(tmp_path: Path) -> None:
    bodies = [_body(i) for i in range(30)]
    bodies[17] = bodies[17][:-5]  # cut short: not JSON
    path = tmp_path / "j.mcap"
    _handmade(path, bodies)
    rec = open_recording(path)
    with pytest.raises(InvalidMessageError, match=r"/WE/lvdt at t = 1.7 s .* not valid JSON"):
        rec.read("xLvdt")
    rec = open_recording(path, salvage=True)
    _, data = rec.read(["xLvdt", "tyLvdt"])
    np.testing.assert_array_equal(data[0], np.arange(17.0))
    assert isinstance(rec.damage, InvalidMessageError)


@pytest.mark.parametrize(
    ("override", "what"),
    [({"zLvdt": "7.5"}, "zLvdt"), ({"zLvdt": None}, "zLvdt"), ({"zLvdt": [1.0]}, "zLvdt")],
)
def test_wrong_field_type_is_a_schema_mismatch(
    tmp_path: Path, override: dict[str, object], what: str
) -> None:
    bodies = [_body(i) for i in range(30)]
    bodies[22] = _body(22, **override)
    path = tmp_path / "s.mcap"
    _handmade(path, bodies)
    with pytest.raises(SchemaMismatchError, match=rf"t = 2.2 s .* no numeric field '{what}'"):
        open_recording(path).read(["xLvdt", "zLvdt"])
    rec = open_recording(path, salvage=True)
    _, data = rec.read(["zLvdt"])
    np.testing.assert_array_equal(data[0], -np.arange(22.0))


def test_missing_field_is_a_schema_mismatch(tmp_path: Path) -> None:
    import orjson

    bodies = [_body(i) for i in range(30)]
    obj = orjson.loads(bodies[5])
    del obj["tyLvdt"]
    bodies[5] = orjson.dumps(obj)
    path = tmp_path / "m.mcap"
    _handmade(path, bodies)
    rec = open_recording(path)
    _, ok = rec.read("xLvdt")  # the other fields are still readable
    np.testing.assert_array_equal(ok[0], np.arange(30.0))
    with pytest.raises(SchemaMismatchError, match=r"t = 0.5 s .* 'tyLvdt' \(its keys: timestamp"):
        rec.read("tyLvdt")


def test_random_damage_never_leaks_a_foreign_exception(good, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Byte flips and cuts anywhere: only RecordingError, never EndOfFile, struct.error..."""
    path, _, _ = good
    src = path.read_bytes()
    rng = np.random.default_rng(7)
    bad = tmp_path / "fuzz.mcap"
    for trial in range(150):
        data = bytearray(src)
        if trial % 3 == 0:
            data = data[: int(rng.integers(0, len(data)))]
        else:
            for pos in rng.integers(0, len(data), size=int(rng.integers(1, 4))):
                data[pos] = int(rng.integers(0, 256))
        bad.write_bytes(bytes(data))
        for salvage in (False, True):
            try:
                rec = open_recording(bad, salvage=salvage)
                rec.read(list(rec.signals) or ["xLvdt"], on_timing="ignore")
                rec.check()
                rec.alarms()
            except RecordingError:
                pass


def test_bodies_in_another_key_order_or_spacing_read_correctly(tmp_path: Path) -> None:
    """Not damage: JSON is JSON; a reordered or spaced body gives the same numbers."""
    import orjson

    bodies = []
    for i in range(30):
        t = T0_NS + i * 100_000_000
        ts = {"sec": t // 10**9, "nsec": t % 10**9}
        if i % 3 == 0:
            obj = {"tyLvdt": 0.5 * i, "zLvdt": -float(i), "timestamp": ts, "xLvdt": float(i)}
            bodies.append(orjson.dumps(obj, option=orjson.OPT_INDENT_2))
        else:
            bodies.append(_body(i, extra="note"))
    path = tmp_path / "o.mcap"
    _handmade(path, bodies)
    _, data = open_recording(path).read(["xLvdt", "zLvdt", "tyLvdt"])
    np.testing.assert_array_equal(data[0], np.arange(30.0))
    np.testing.assert_array_equal(data[1], -np.arange(30.0))
    np.testing.assert_array_equal(data[2], 0.5 * np.arange(30.0))


def test_unknown_compression_is_unsupported_not_corrupt(tmp_path: Path) -> None:
    from recordings import UnsupportedRecordingError

    path = tmp_path / "brotli.mcap"
    _handmade(path, [_body(i) for i in range(10)])
    data = bytearray(path.read_bytes())
    offsets = _chunk_offsets(path)
    # the chunk's compression string follows start, end, size, crc: "zstd" -> "brot"
    at = offsets[0] + 9 + 28 + 4
    assert data[at : at + 4] == b"zstd"
    data[at : at + 4] = b"brot"
    path.write_bytes(bytes(data))
    with pytest.raises(UnsupportedRecordingError, match="compression 'brot'; only zstd, lz4"):
        open_recording(path).read("xLvdt")


def _official(
    tmp_path: Path, compression: CompressionType, **options: object
) -> tuple[Path, dict[str, np.ndarray], list[int]]:
    """An official-writer file in the contract's layout, 200 samples in many chunks."""
    path = tmp_path / f"official-{compression.name.lower()}.mcap"
    sig = make_signals(200, seed=11)
    write_official(path, sig, compression=compression, **options)
    return path, sig, _top_level_chunks(path)


def _top_level_chunks(path: Path) -> list[int]:
    """Offsets of the top-level Chunk records (the data section walked by hand)."""
    data = path.read_bytes()
    pos, out = 8, []
    while pos < len(data) - 8:
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            out.append(pos)
        if op == 0x02:
            break
        pos += 9 + length
    return out


@pytest.mark.parametrize(
    "compression", [CompressionType.LZ4, CompressionType.ZSTD, CompressionType.NONE]
)
def test_chunk_cut_short_names_file_and_offset(
    tmp_path: Path, compression: CompressionType
) -> None:
    """A chunk whose records were cut short (record and sizes shrunk to match, no summary)."""
    path, sig, offsets = _official(
        tmp_path,
        compression,
        use_statistics=False,
        index_types=IndexType.NONE,
        repeat_channels=False,
        repeat_schemas=False,
        use_summary_offsets=False,
    )
    assert len(offsets) > 4
    at = offsets[3]
    data = bytearray(path.read_bytes())
    (length,) = struct.unpack_from("<Q", data, at + 1)
    comp_len = len(compression.name) if compression != CompressionType.NONE else 0
    size_at = at + 9 + 8 + 8 + 8 + 4 + 4 + comp_len  # the records' byte length
    (n,) = struct.unpack_from("<Q", data, size_at)
    cut = 12
    struct.pack_into("<Q", data, at + 1, length - cut)
    struct.pack_into("<Q", data, size_at, n - cut)
    del data[size_at + 8 + n - cut : size_at + 8 + n]
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(CorruptRecordingError, match=rf"cut\.mcap: chunk at byte {at}") as err:
        open_recording(bad).read(list(SIGNALS))
    assert isinstance(err.value, RecordingError)
    rec = open_recording(bad, salvage=True)
    assert isinstance(rec.damage, CorruptRecordingError)
    _, got = rec.read(list(SIGNALS), on_timing="ignore")
    assert 0 < got.shape[1] < 200
    np.testing.assert_array_equal(got[3], sig["xLvdt"][: got.shape[1]])


def test_lz4_chunk_with_a_bad_crc(tmp_path: Path) -> None:
    path, sig, offsets = _official(tmp_path, CompressionType.LZ4)
    at = offsets[2]
    crc_at = at + 9 + 24
    data = bytearray(path.read_bytes())
    data[crc_at] ^= 0x01
    bad = tmp_path / "crc.mcap"
    bad.write_bytes(bytes(data))
    rec = open_recording(bad)  # the summary is sound: the damage is met when reading
    with pytest.raises(
        CorruptRecordingError, match=rf"crc\.mcap: chunk at byte {at} fails its CRC"
    ):
        rec.read(list(SIGNALS))
    assert isinstance(rec.check(), CorruptRecordingError)
    rec = open_recording(bad, salvage=True)
    _, got = rec.read(list(SIGNALS), on_timing="ignore")
    assert isinstance(rec.damage, CorruptRecordingError)
    assert 0 < got.shape[1] < 200
    np.testing.assert_array_equal(got[0], sig["xCorr"][: got.shape[1]])


def test_lz4_chunk_with_damaged_data(tmp_path: Path) -> None:
    path, _, offsets = _official(tmp_path, CompressionType.LZ4)
    at = offsets[1]
    data = bytearray(path.read_bytes())
    payload = at + 9 + 8 + 8 + 8 + 4 + 4 + 3 + 8
    data[payload + 4 : payload + 40] = b"\xff" * 36  # past the frame's magic number
    bad = tmp_path / "lz4data.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(CorruptRecordingError, match=rf"lz4data\.mcap: chunk at byte {at}"):
        open_recording(bad).read(list(SIGNALS))


def test_random_damage_to_lz4_never_leaks_a_foreign_exception(tmp_path: Path) -> None:
    path, _, _ = _official(tmp_path, CompressionType.LZ4)
    src = path.read_bytes()
    rng = np.random.default_rng(8)
    bad = tmp_path / "fuzz.mcap"
    for trial in range(60):
        data = bytearray(src)
        if trial % 3 == 0:
            data = data[: int(rng.integers(0, len(data)))]
        else:
            for pos in rng.integers(0, len(data), size=int(rng.integers(1, 4))):
                data[pos] = int(rng.integers(0, 256))
        bad.write_bytes(bytes(data))
        for salvage in (False, True):
            try:
                rec = open_recording(bad, salvage=salvage)
                rec.read(list(rec.signals) or ["xLvdt"], on_timing="ignore")
                rec.check()
            except RecordingError:
                pass


def _summary_records(data: bytes) -> list[tuple[int, int, int]]:
    """(opcode, offset, length) of each summary record (the footer read by hand)."""
    foot = len(data) - 8 - 29
    start, offsets_start = struct.unpack_from("<QQ", data, foot + 9)
    end = offsets_start or foot
    out, pos = [], start
    while pos < end:
        op, length = struct.unpack_from("<BQ", data, pos)
        out.append((op, pos, length))
        pos += 9 + length
    return out


def _doctor_statistics(src: Path, tmp_path: Path, at: int, value: int, fmt: str) -> Path:
    """Overwrite one field of the Statistics record (``at`` bytes into it); drop the CRC."""
    data = bytearray(src.read_bytes())
    (stats,) = [pos for op, pos, _ in _summary_records(bytes(data)) if op == 0x0B]
    struct.pack_into(fmt, data, stats + 9 + at, value)
    struct.pack_into("<I", data, len(data) - 8 - 4, 0)  # summary CRC 0: not checked
    out = tmp_path / "doctored.mcap"
    out.write_bytes(bytes(data))
    return out


def test_check_compares_the_statistics_with_the_data(good, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path, _, offsets = good
    assert open_recording(path).check() is None
    # message_count (u64 at 0): the summary claims one message more than the chunks hold
    bad = _doctor_statistics(path, tmp_path, 0, 501, "<Q")
    rec = open_recording(bad)
    assert rec.message_count == 501  # opening trusts the summary ...
    err = rec.check()  # ... check() does not
    assert isinstance(err, CorruptRecordingError)
    assert re.search(r"doctored\.mcap: the summary at byte \d+ disagrees", str(err))
    assert "Statistics count 501 messages, the data section holds 500" in str(err)
    # chunk_count (u32 after message, schema, channel, attachment, metadata counts)
    bad = _doctor_statistics(path, tmp_path, 8 + 2 + 4 + 4 + 4, len(offsets) + 1, "<I")
    err = open_recording(bad).check()
    assert isinstance(err, CorruptRecordingError)
    assert f"count {len(offsets) + 1} chunks, the data section holds {len(offsets)}" in str(err)
    # message_end_time (u64 after the chunk count)
    bad = _doctor_statistics(path, tmp_path, 8 + 2 + 4 + 4 + 4 + 4 + 8, T0_NS, "<Q")
    err = open_recording(bad).check()
    assert isinstance(err, CorruptRecordingError)
    assert "span" in str(err)


def test_statistics_without_chunk_indexes_still_find_every_chunk(good, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Chunk Index records turned into padding-free unknown records: the data are scanned."""
    path, sig, _ = good
    data = bytearray(path.read_bytes())
    for op, pos, _ in _summary_records(bytes(data)):
        if op == 0x08:
            data[pos] = 0x80  # an opcode this reader does not know: skipped
    struct.pack_into("<I", data, len(data) - 8 - 4, 0)
    bad = tmp_path / "nochx.mcap"
    bad.write_bytes(bytes(data))
    rec = open_recording(bad)
    _, got = rec.read(list(SIGNALS))
    np.testing.assert_array_equal(got[3], sig["xLvdt"])
    assert rec.check() is None
