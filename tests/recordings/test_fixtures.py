"""Golden tiny recordings (tests/recordings/fixtures, made by make_fixtures.py) read back
against the JSON sidecar that describes each one."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import recordings
from recordings import open_recording

FIXTURES = Path(__file__).resolve().parent / "fixtures"
GOOD = ["tiny_we", "two_suspensions", "foreign"]
DAMAGED = ["truncated", "bad_crc"]


def _sidecar(name: str) -> dict:  # type: ignore[type-arg]
    return json.loads((FIXTURES / f"{name}.json").read_text())


@pytest.mark.parametrize("name", GOOD)
def test_golden_recording_matches_its_sidecar(name: str) -> None:
    want = _sidecar(name)
    rec = open_recording(FIXTURES / f"{name}.mcap", mapping=want.get("mapping"))
    assert list(rec.suspensions) == want["suspensions"]
    assert set(rec.signals) == set(want["signals"])
    assert rec.sample_rate_hz == pytest.approx(want["sample_rate_hz"], rel=1e-9)
    assert rec.start_ns == want["start_ns"]
    assert rec.duration_s == pytest.approx(want["duration_s"])
    assert rec.message_count == want["message_count"]
    assert rec.metadata == want["metadata"]
    signals = list(want["data"])
    t_s, data = rec.read(signals)
    np.testing.assert_allclose(t_s, want["t_s"], rtol=0, atol=1e-9)
    for i, s in enumerate(signals):
        np.testing.assert_array_equal(data[i], want["data"][s])
    for a, w in zip(rec.attachments, want.get("attachments", []), strict=True):
        assert (a.name, a.media_type) == (w["name"], w["media_type"])
    if "attachments" in want:
        assert rec.model_document() == want["attachments"][0]["document"]
    assert rec.alarms() == want.get("alarms", [])
    if "topics" in want:
        assert list(rec.topics) == sorted(want["topics"])
    assert rec.check() is None


@pytest.mark.parametrize("name", DAMAGED)
def test_golden_damaged_recording(name: str) -> None:
    want = _sidecar(name)
    path = FIXTURES / f"{name}.mcap"
    if "error" in want:
        err = getattr(recordings, want["error"]["class"])
        with pytest.raises(err, match=want["error"]["match"]):
            open_recording(path)
    else:
        err = getattr(recordings, want["error_on_read"]["class"])
        with pytest.raises(err, match=want["error_on_read"]["match"]):
            open_recording(path).read(list(want["salvage"]["data"]))
    rec = open_recording(path, salvage=True)
    signals = list(want["salvage"]["data"])
    _, data = rec.read(signals)
    assert data.shape == (len(signals), want["salvage"]["n_samples"])
    for i, s in enumerate(signals):
        np.testing.assert_array_equal(data[i], want["salvage"]["data"][s])
    assert rec.damage is not None
