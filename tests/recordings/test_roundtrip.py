"""Write, read back: identical arrays, metadata, attachments, alarms; windows and blocks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rec_helpers import SIGNALS, T0_NS, make_signals, write_recording

from recordings import (
    RecordingWriter,
    SchemaMismatchError,
    UnknownSignalError,
    open_recording,
)


def test_round_trip_is_exact(small: tuple[Path, dict[str, np.ndarray]]) -> None:
    path, sig = small
    rec = open_recording(path)
    assert rec.suspensions == ("WE",)
    assert set(rec.signals) == set(SIGNALS)
    assert rec.sample_rate_hz == 50.0
    assert rec.start_ns == T0_NS
    assert rec.duration_s == pytest.approx(10.0)
    assert rec.metadata == {
        "suspension": "WE",
        "sample_rate_hz": "50",
        "excitation": "xCorr",
        "description": "test",
    }
    assert rec.message_count == 1000
    assert rec.complete
    assert rec.damage is None
    t_s, data = rec.read(list(SIGNALS))
    assert data.shape == (6, 500)
    assert data.dtype == np.float64
    for i, k in enumerate(SIGNALS):
        np.testing.assert_array_equal(data[i], sig[k])
    np.testing.assert_allclose(t_s, np.arange(500) / 50.0, rtol=0, atol=1e-12)
    assert rec.timing_report().ok
    assert rec.check() is None


def test_reader_agrees_with_the_mcap_library(small: tuple[Path, dict[str, np.ndarray]]) -> None:
    """The mcap package's own reader (an oracle) sees the contract's layout."""
    path, sig = small
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {"/WE/coils", "/WE/lvdt"}
        for c in topics.values():
            assert c.message_encoding == "json"
            assert summary.schemas[c.schema_id].encoding == "jsonschema"
        names = {summary.schemas[c.schema_id].name for c in topics.values()}
        assert names == {"modescope.Coils", "modescope.Lvdt"}
        assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)
        lvdt = []
        for _, _, m in reader.iter_messages(topics=["/WE/lvdt"]):
            body = json.loads(m.data)
            assert m.log_time == m.publish_time
            assert body["timestamp"]["sec"] * 10**9 + body["timestamp"]["nsec"] == m.log_time
            lvdt.append(body["xLvdt"])
        meta = list(reader.iter_metadata())
        assert meta[0].name == "modescope.session"
    np.testing.assert_array_equal(lvdt, sig["xLvdt"])


def test_schemas_are_json_schemas_with_a_time(small: tuple[Path, dict[str, np.ndarray]]) -> None:
    path, _ = small
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    for s in summary.schemas.values():
        schema = json.loads(s.data)
        assert schema["type"] == "object"
        assert schema["properties"]["timestamp"]["properties"].keys() == {"sec", "nsec"}
        fields = [k for k in schema["properties"] if k != "timestamp"]
        assert set(schema["required"]) == {"timestamp", *fields}


def test_window_and_blocks_give_the_same_numbers(
    small: tuple[Path, dict[str, np.ndarray]],
) -> None:
    path, sig = small
    rec = open_recording(path)
    t_s, data = rec.read(["xLvdt", "tyCorr"], start_s=2.0, stop_s=4.5)
    np.testing.assert_array_equal(data[0], sig["xLvdt"][100:225])
    np.testing.assert_array_equal(data[1], sig["tyCorr"][100:225])
    assert t_s[0] == pytest.approx(2.0)
    assert t_s[-1] == pytest.approx(4.48)
    full_t, full = rec.read(list(SIGNALS))
    parts = list(rec.blocks(list(SIGNALS), 64))
    assert [p[1].shape[1] for p in parts] == [64] * 7 + [500 - 7 * 64]
    np.testing.assert_array_equal(np.concatenate([p[1] for p in parts], axis=1), full)
    np.testing.assert_array_equal(np.concatenate([p[0] for p in parts]), full_t)


def test_chunks_close_every_second_of_data(tmp_path: Path) -> None:
    path = tmp_path / "c.mcap"
    write_recording(path, 500, chunk_duration_s=1.0)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert len(summary.chunk_indexes) == 10
    assert max(ci.message_end_time - ci.message_start_time for ci in summary.chunk_indexes) < 1e9


def test_model_attachment_and_alarms_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    doc = {"format": "modescope.model/1", "A": [[0.5]], "sample_rate_hz": 50.0}
    sig = make_signals(100)
    with RecordingWriter(path, suspension="WE", sample_rate_hz=50) as w:
        w.write_block(T0_NS, sig)
        w.attach_model(doc)
        w.log_alarm(T0_NS + 10**9, {"kind": "frequency", "state": "firing", "severity": "MAJOR"})
        w.log_alarm(T0_NS + 5 * 10**8, {"kind": "damping", "state": "pending", "mode": 3})
    rec = open_recording(path)
    assert [a.name for a in rec.attachments] == ["model.json"]
    assert rec.attachments[0].media_type == "application/json"
    assert rec.model_document() == doc
    alarms = rec.alarms()
    assert [a["kind"] for a in alarms] == ["damping", "frequency"]
    assert alarms[1]["t_ns"] == T0_NS + 10**9
    # alarms do not become signals and do not disturb the data
    assert set(rec.signals) == set(SIGNALS)
    _, data = rec.read("xLvdt")
    np.testing.assert_array_equal(data[0], sig["xLvdt"])


def test_two_suspensions_share_a_file(tmp_path: Path) -> None:
    path = tmp_path / "two.mcap"
    a, b = make_signals(50, 1), make_signals(50, 2)
    with RecordingWriter(path, suspension=["WE", "NE"], sample_rate_hz=10) as w:
        block = {f"WE/{k}": v for k, v in a.items()} | {f"NE/{k}": v for k, v in b.items()}
        w.write_block(T0_NS, block)
        with pytest.raises(SchemaMismatchError, match="qualified"):
            w.write_block(T0_NS, {"xLvdt": a["xLvdt"]})
    rec = open_recording(path)
    assert rec.suspensions == ("WE", "NE")
    assert "WE/xLvdt" in rec.signals
    assert "NE/tyCorr" in rec.signals
    assert "xLvdt" not in rec.signals
    _, data = rec.read(["WE/xLvdt", "NE/xLvdt"])
    np.testing.assert_array_equal(data, np.stack([a["xLvdt"], b["xLvdt"]]))
    with pytest.raises(UnknownSignalError, match="no signal 'xLvdt'"):
        rec.read("xLvdt")


@pytest.mark.parametrize(
    ("block", "match"),
    [
        ({"xLvdt": np.zeros(3)}, "zLvdt, tyLvdt missing"),
        ({"fooLvdt": np.zeros(3)}, "not a contract signal"),
        ({"xLvdt": np.zeros(3), "zLvdt": np.zeros(4), "tyLvdt": np.zeros(3)}, "4 samples"),
        ({"xLvdt": [0, np.nan, 0], "zLvdt": np.zeros(3), "tyLvdt": np.zeros(3)}, "index 1"),
        ({"xLvdt": np.zeros((3, 1)), "zLvdt": np.zeros(3), "tyLvdt": np.zeros(3)}, "shape"),
    ],
)
def test_writer_names_the_culprit(tmp_path: Path, block: dict[str, object], match: str) -> None:
    with (
        RecordingWriter(tmp_path / "w.mcap", suspension="WE", sample_rate_hz=50) as w,
        pytest.raises(SchemaMismatchError, match=match),
    ):
        w.write_block(T0_NS, block)  # type: ignore[arg-type]


def test_unknown_signal_lists_the_known_ones(small: tuple[Path, dict[str, np.ndarray]]) -> None:
    rec = open_recording(small[0])
    with pytest.raises(UnknownSignalError, match=r"no signal 'xLvdtt' \(signals: xCorr"):
        rec.read(["xLvdtt"])


def test_accelerometers_topic_round_trips(tmp_path: Path) -> None:
    path = tmp_path / "acc.mcap"
    rng = np.random.default_rng(2)
    acc = {k: rng.standard_normal(30) for k in ("xAcc", "zAcc", "tyAcc")}
    with RecordingWriter(path, suspension="NE", sample_rate_hz=50) as w:
        w.write_block(T0_NS, acc | make_signals(30))
    rec = open_recording(path)
    assert "/NE/accelerometers" in rec.topics
    _, data = rec.read(["tyAcc", "xAcc"])
    np.testing.assert_array_equal(data, np.stack([acc["tyAcc"], acc["xAcc"]]))


def test_blocks_and_read_agree_on_a_window(small: tuple[Path, dict[str, np.ndarray]]) -> None:
    rec = open_recording(small[0])
    t_full, full = rec.read(["zLvdt"], start_s=1.5, stop_s=7.25)
    parts = list(rec.blocks(["zLvdt"], 100, start_s=1.5, stop_s=7.25))
    np.testing.assert_array_equal(np.concatenate([p[1] for p in parts], axis=1), full)
    np.testing.assert_array_equal(np.concatenate([p[0] for p in parts]), t_full)
    assert full.shape[1] == round((7.25 - 1.5) * 50)


def test_recording_closes(small: tuple[Path, dict[str, np.ndarray]]) -> None:
    from recordings import RecordingError

    with open_recording(small[0]) as rec:
        _, data = rec.read("xLvdt")
    np.testing.assert_array_equal(data[0], small[1]["xLvdt"])
    with pytest.raises(RecordingError, match="closed"):
        rec.read("xLvdt")


def test_large_files_are_memory_mapped(
    small: tuple[Path, dict[str, np.ndarray]], monkeypatch: pytest.MonkeyPatch
) -> None:
    import mmap

    from recordings import _files

    monkeypatch.setattr(_files, "_MAP_BYTES", 1)
    rec = open_recording(small[0])
    assert isinstance(rec._buf, mmap.mmap)
    _, data = rec.read("tyLvdt")
    np.testing.assert_array_equal(data[0], small[1]["tyLvdt"])
    # rewriting the path while it is mapped leaves the open recording intact
    write_recording(small[0], 10, seed=9)
    _, again = rec.read("tyLvdt")
    np.testing.assert_array_equal(again[0], small[1]["tyLvdt"])
    rec.close()


def test_shipped_schema_files_match_the_written_schemas() -> None:
    """recordings/schemas/*.json (for other tools) are the schemas the writer embeds."""
    from recordings.schema import TOPICS, alarm_schema, signal_schema

    folder = Path(__file__).resolve().parents[2] / "recordings" / "schemas"
    expected = {f"{t.schema_name}.json": signal_schema(t) for t in TOPICS}
    expected["foxglove.Log.json"] = alarm_schema()
    assert sorted(p.name for p in folder.glob("*.json")) == sorted(expected)
    for name, schema in expected.items():
        assert json.loads((folder / name).read_text()) == schema
