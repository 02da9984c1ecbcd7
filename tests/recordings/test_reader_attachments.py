"""Attachments of a recording: by name, the last model document, refusals as sentences."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.writer import Writer
from rec_helpers import T0_NS, make_signals

from recordings import (
    InvalidMessageError,
    RecordingError,
    RecordingWriter,
    UnknownSignalError,
    open_recording,
)


def test_the_last_model_document_wins_and_names_are_read_back(tmp_path: Path) -> None:
    path = tmp_path / "two_models.mcap"
    with RecordingWriter(path, suspension="WE", sample_rate_hz=50) as w:
        w.write_block(T0_NS, make_signals(50))
        w.attach_model({"format": "modescope.model/1", "A": [[0.1]]}, name="old.json")
        w.attach_model({"format": "modescope.model/1", "A": [[0.9]]}, name="new.json")
    with open_recording(path) as rec:
        assert [a.name for a in rec.attachments] == ["old.json", "new.json"]
        assert rec.model_document() == {"format": "modescope.model/1", "A": [[0.9]]}
        assert b'"A":[[0.1]]' in rec.attachment("old.json")
        with pytest.raises(UnknownSignalError, match=r"no attachment 'x.json' .*old.json, new"):
            rec.attachment("x.json")
    with pytest.raises(RecordingError, match="the recording is closed"):
        rec.attachment("old.json")


def test_a_model_attachment_that_is_not_json_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "bad_model.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        w.add_attachment(
            create_time=T0_NS,
            log_time=T0_NS,
            name="m.json",
            media_type="application/json",
            data=b"{not json",
        )
        w.finish()
    rec = open_recording(path)
    assert rec.attachments[0].size == len(b"{not json")
    with pytest.raises(InvalidMessageError, match=r"attachment 'm.json' is not valid JSON"):
        rec.model_document()


def test_a_recording_without_attachments_has_no_model(tmp_path: Path) -> None:
    path = tmp_path / "plain.mcap"
    with RecordingWriter(path, suspension="WE", sample_rate_hz=50) as w:
        w.write_block(T0_NS, make_signals(20))
    rec = open_recording(path)
    assert rec.attachments == ()
    assert rec.model_document() is None
    with pytest.raises(UnknownSignalError, match=r"\(attachments: none\)"):
        rec.attachment("model.json")
