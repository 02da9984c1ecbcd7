"""Every kind of damage gives its documented error; salvage keeps what came before it."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from rec_helpers import SIGNALS, T0_NS, write_recording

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


def test_lz4_chunks_are_unsupported_not_corrupt(tmp_path: Path) -> None:
    from recordings import UnsupportedRecordingError

    path = tmp_path / "lz4.mcap"
    _handmade(path, [_body(i) for i in range(10)])
    data = bytearray(path.read_bytes())
    offsets = _chunk_offsets(path)
    # the chunk's compression string follows start, end, size, crc: "zstd" -> "lz4!"
    at = offsets[0] + 9 + 28 + 4
    assert data[at : at + 4] == b"zstd"
    data[at : at + 4] = b"lz4!"
    path.write_bytes(bytes(data))
    with pytest.raises(UnsupportedRecordingError, match="compression 'lz4!'"):
        open_recording(path).read("xLvdt")
