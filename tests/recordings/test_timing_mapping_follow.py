"""Gaps and duplicates reported (never bridged), foreign recordings by mapping, tailing."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pytest
from mcap.writer import CompressionType, IndexType, Writer
from rec_helpers import SIGNALS, T0_NS, make_signals

from recordings import (
    RecordingWriter,
    TimingWarning,
    UnknownSignalError,
    open_recording,
)


def test_gap_duplicate_and_out_of_order_are_reported(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"
    a, b, c = make_signals(100, 1), make_signals(100, 2), make_signals(10, 3)
    with RecordingWriter(path, suspension="WE", sample_rate_hz=50) as w:
        w.write_block(T0_NS, a)  # 0 .. 1.98 s
        w.write_block(T0_NS + 3 * 10**9, b)  # a 1.02 s gap after 1.98 s
        w.write_block(T0_NS + 4 * 10**9, c)  # goes back to 4.0 s: out of order + duplicates
    rec = open_recording(path)
    report = rec.timing_report(["xLvdt"])
    assert report.count("gap") == 1
    gap = next(i for i in report.issues if i.kind == "gap")
    assert gap.t_s == pytest.approx(1.98)
    assert gap.duration_s == pytest.approx(1.02)
    assert report.count("out_of_order") == 1
    assert report.count("duplicate") == 0  # within the channel, file order: one jump back
    with pytest.warns(TimingWarning, match=r"2 gap\(s\), 0 duplicate\(s\), 2 out-of-order"):
        t_s, data = rec.read(["xLvdt", "zCorr"])
    assert t_s.size == 210  # nothing invented in the gap, nothing dropped
    assert np.all(np.diff(t_s) >= 0)
    assert np.max(np.diff(t_s)) == pytest.approx(1.02)
    # the late block's samples sit at their times, duplicates of b's kept side by side
    k = np.flatnonzero(np.isclose(t_s, 4.0))
    assert len(k) == 2
    assert set(data[0, k]) == {b["xLvdt"][50], c["xLvdt"][0]}


def test_regular_recording_reads_without_warning(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with RecordingWriter(path, suspension="WE", sample_rate_hz=50) as w:
        w.write_block(T0_NS, make_signals(200))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        open_recording(path).read(list(SIGNALS))


def _foreign(path: Path, **options: Any) -> dict[str, np.ndarray]:
    """Another tool's file: other topics and fields, nested, one topic per channel, no session."""
    rng = np.random.default_rng(5)
    n = 200
    x, yaw, drive = rng.standard_normal((3, n))
    with path.open("wb") as f:
        w = Writer(f, **options)
        w.start(profile="", library="elsewhere")
        sid = w.register_schema("ext.Pose", "jsonschema", b"{}")
        pose = w.register_channel("/ext/ip.pose", "json", sid)
        cmd = w.register_channel("/ext/drive", "json", sid)
        for i in range(n):
            t = T0_NS + i * 40_000_000  # 25 Hz
            body = {
                "header": {"stamp": t},
                "position": {"x": float(x[i]), "yaw": float(yaw[i])},
                "q": 1,
            }
            w.add_message(pose, t, orjson.dumps(body), t, i)
            if i % 2 == 0:  # the drive at half rate, its own timestamps
                t2 = t + 10_000_000
                w.add_message(cmd, t2, orjson.dumps({"value": float(drive[i])}), t2, i)
        w.finish()
    return {"x": x, "yaw": yaw, "drive": drive[::2]}


@pytest.mark.parametrize(
    "options",
    [
        {},
        # channels only in the data section (inside the chunks): found there
        {"repeat_channels": False, "repeat_schemas": False},
        # neither statistics nor indexes: counts and times from the data
        {
            "use_statistics": False,
            "index_types": IndexType.NONE,
            "compression": CompressionType.LZ4,
        },
    ],
    ids=["summary", "no-channels-in-summary", "no-statistics-lz4"],
)
def test_foreign_recording_through_a_mapping(tmp_path: Path, options: dict[str, Any]) -> None:
    path = tmp_path / "foreign.mcap"
    truth = _foreign(path, **options)
    mapping = {
        "xLvdt": "/ext/ip.pose.position.x",
        "tyLvdt": "/ext/ip.pose.position.yaw",
        "xCorr": "/ext/drive.value",
    }
    rec = open_recording(path, mapping=mapping)
    assert rec.metadata == {}
    assert rec.message_count == 300
    assert rec.check() is None
    assert rec.sample_rate_hz == pytest.approx(25.0)  # from the timestamps
    assert rec.signal_topic("tyLvdt") == "/ext/ip.pose.position.yaw"
    _, data = rec.read(["xLvdt", "tyLvdt"])
    np.testing.assert_array_equal(data[0], truth["x"])
    np.testing.assert_array_equal(data[1], truth["yaw"])
    with pytest.warns(TimingWarning):  # the drive is at half rate: gaps on its channel
        t_s, both = rec.read(["xLvdt", "xCorr"])
    # different timestamps are not merged: union of times, NaN where a topic has none
    assert t_s.size == 300
    np.testing.assert_array_equal(both[0][~np.isnan(both[0])], truth["x"])
    np.testing.assert_array_equal(both[1][~np.isnan(both[1])], truth["drive"])


def test_mapping_to_a_missing_topic_says_so(tmp_path: Path) -> None:
    path = tmp_path / "foreign.mcap"
    _foreign(path)
    with pytest.raises(UnknownSignalError, match=r"'/nope\.x'.*topics: /ext/drive, /ext/ip\.pose"):
        open_recording(path, mapping={"xLvdt": "/nope.x"})


def test_follow_a_recording_being_written(tmp_path: Path) -> None:
    """The injected sleep writes the next seconds of data: a writer and a follower in turn."""
    path = tmp_path / "live.mcap"
    sig = make_signals(500)
    w = RecordingWriter(path, suspension="WE", sample_rate_hz=50, chunk_duration_s=1.0)
    w.write_block(T0_NS, {k: v[:60] for k, v in sig.items()})
    written = [60]
    seen_after: list[int] = []

    def sleep(_: float) -> None:
        k = written[-1]
        if k >= 500:
            w.close()
            return
        w.write_block(T0_NS + k * 20_000_000, {key: v[k : k + 45] for key, v in sig.items()})
        written.append(k + 45)

    rec = open_recording(path, salvage=True)  # no footer yet
    assert not rec.complete
    blocks = []
    for t_s, data in rec.follow(["xLvdt", "tyCorr"], poll_s=0.5, sleep=sleep):
        blocks.append((t_s, data))
        seen_after.append(written[-1])
    t_all = np.concatenate([b[0] for b in blocks])
    d_all = np.concatenate([b[1] for b in blocks], axis=1)
    np.testing.assert_array_equal(d_all[0], sig["xLvdt"])
    np.testing.assert_array_equal(d_all[1], sig["tyCorr"])
    np.testing.assert_allclose(t_all, np.arange(500) / 50, atol=1e-9)
    # the follower saw data while the writer was still writing (flushed every second)
    assert len(blocks) > 5
    assert seen_after[0] < 500


def test_follow_gives_up_on_a_silent_file(tmp_path: Path) -> None:
    path = tmp_path / "stalled.mcap"
    calls: list[float] = []
    with RecordingWriter(path, suspension="WE", sample_rate_hz=50) as w:
        w.write_block(T0_NS, make_signals(120))
        rec = open_recording(path, salvage=True)
        out = list(rec.follow("xLvdt", poll_s=1.0, idle_timeout_s=3.0, sleep=calls.append))
    assert sum(b[1].shape[1] for b in out) == 100  # two closed chunks; the third is open
    assert calls == [1.0, 1.0, 1.0]


def test_unchunked_foreign_recording(tmp_path: Path) -> None:
    """MCAP without chunks (a valid layout other tools write) reads like a chunked one."""
    path = tmp_path / "flat.mcap"
    rng = np.random.default_rng(8)
    x = rng.standard_normal(40)
    with path.open("wb") as f:
        w = Writer(f, use_chunking=False)
        w.start()
        w.add_metadata("modescope.session", {"suspension": "WE", "sample_rate_hz": "10"})
        sid = w.register_schema("modescope.Lvdt", "jsonschema", b"{}")
        ch = w.register_channel("/WE/lvdt", "json", sid)
        for i in range(40):
            t = T0_NS + i * 100_000_000
            body = {"timestamp": {"sec": t // 10**9, "nsec": t % 10**9}, "xLvdt": float(x[i])}
            w.add_message(ch, t, orjson.dumps(body | {"zLvdt": 0.0, "tyLvdt": 0.0}), t, i)
        w.finish()
    rec = open_recording(path)
    assert rec.message_count == 40
    assert rec.duration_s == pytest.approx(4.0)
    _, data = rec.read("xLvdt", start_s=1.0)
    np.testing.assert_array_equal(data[0], x[10:])
    assert rec.check() is None


def test_follow_from_the_end_skips_what_is_there(tmp_path: Path) -> None:
    path = tmp_path / "tail.mcap"
    sig = make_signals(300)
    w = RecordingWriter(path, suspension="WE", sample_rate_hz=50)
    w.write_block(T0_NS, {k: v[:100] for k, v in sig.items()})  # two closed chunks

    def sleep(_: float) -> None:
        if w.samples_written < 300:
            k = w.samples_written
            w.write_block(T0_NS + k * 20_000_000, {key: v[k : k + 100] for key, v in sig.items()})
        else:
            w.close()

    rec = open_recording(path, salvage=True)
    out = list(rec.follow("xLvdt", poll_s=0.1, sleep=sleep, from_start=False))
    got = np.concatenate([b[1][0] for b in out])
    np.testing.assert_array_equal(got, sig["xLvdt"][100:])
    assert np.concatenate([b[0] for b in out])[0] == pytest.approx(2.0)


@pytest.mark.parametrize("block_len", [1, 7, 64, 10_000])
def test_blocks_equal_read_when_topics_sit_in_different_chunks(
    tmp_path: Path, block_len: int
) -> None:
    """Each topic's second of data in its own chunk, the other topic lagging one chunk."""
    path = tmp_path / "lag.mcap"
    rng = np.random.default_rng(4)
    a, b = rng.standard_normal((2, 60))
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        ca = w.register_channel("/a", "json", sid)
        cb = w.register_channel("/b", "json", sid)
        for sec in range(6):
            for ch, v in ((ca, a), (cb, b)):
                for i in range(sec * 10, sec * 10 + 10):
                    t = T0_NS + i * 100_000_000 + (0 if ch == ca else 50_000_000 * (i % 2))
                    w.add_message(ch, t, orjson.dumps({"v": float(v[i])}), t, i)
                w.flush()
        w.finish()
    rec = open_recording(path, mapping={"A": "/a.v", "B": "/b.v"})
    t_all, full = rec.read(["A", "B"], on_timing="ignore")
    assert t_all.size == 90  # A's 60 times and B's 30 shifted ones: a union, never merged
    parts = list(rec.blocks(["A", "B"], block_len))
    np.testing.assert_array_equal(np.concatenate([p[0] for p in parts]), t_all)
    np.testing.assert_array_equal(np.concatenate([p[1] for p in parts], axis=1), full)
    np.testing.assert_array_equal(full[0][~np.isnan(full[0])], a)
    np.testing.assert_array_equal(full[1][~np.isnan(full[1])], b)
