"""The official MCAP reader conformance suite: every file read as its .json says.

The suite (``../shared/conformance/mcap`` beside the repository; see its README) holds
416 files, each ``X.mcap`` with ``X.json``: the records a conforming streaming reader
must see in order (chunks expanded, message indexes left out). Every file is read twice
here: record by record, compared with ``records``; and opened as a recording, whose
message count, time span, schemas, channels, attachments and metadata must be those the
records hold, whatever the summary lacks, and which ``check()`` must find sound.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

from recordings import open_recording
from recordings._records import Attachment, MessageIndex, iter_records

SUITE = Path(__file__).resolve().parents[2].parent / "shared" / "conformance" / "mcap"
FILES = sorted(SUITE.glob("*/*.mcap"))


def test_the_suite_is_there() -> None:
    assert SUITE.is_dir(), (
        f"the MCAP conformance suite is missing: expected it at {SUITE} "
        "(shared/conformance/mcap beside the repository's checkout)"
    )
    assert len(FILES) == 416, f"{SUITE} holds {len(FILES)} .mcap files, the suite has 416"
    missing = [p.name for p in FILES if not p.with_suffix(".json").is_file()]
    assert not missing, f"files without their expectation: {missing[:5]}"


def _value(v: Any) -> Any:
    """A field as the suite's JSON writes it: numbers as strings, bytes as lists of them."""
    if isinstance(v, bool):
        raise TypeError(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, bytes):
        return [str(b) for b in v]
    if isinstance(v, dict):
        return {str(k): _value(x) if not isinstance(x, str) else x for k, x in v.items()}
    if isinstance(v, list):
        return [_value(x) for x in v]
    return v


def _as_suite(record: Any) -> dict[str, Any]:
    fields = {
        f.name: _value(getattr(record, f.name))
        for f in dataclasses.fields(record)
        if not (isinstance(record, Attachment) and f.name == "crc")  # the suite leaves it out
    }
    return {"type": type(record).__name__, "fields": [[k, fields[k]] for k in sorted(fields)]}


def _expected(path: Path) -> list[dict[str, Any]]:
    records: list[dict[str, Any]] = json.loads(path.with_suffix(".json").read_text())["records"]
    return records


def _fields(record: dict[str, Any]) -> dict[str, Any]:
    return dict(record["fields"])


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_records_in_order(path: Path) -> None:
    seen = [
        _as_suite(r)
        for r in iter_records(path.read_bytes(), str(path))
        if not isinstance(r, MessageIndex)
    ]
    assert seen == _expected(path)


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_recording_holds_what_the_records_hold(path: Path) -> None:
    expected = _expected(path)
    by_type: dict[str, list[dict[str, Any]]] = {}
    for r in expected:
        by_type.setdefault(r["type"], []).append(_fields(r))
    rec = open_recording(path)
    messages = by_type.get("Message", [])
    times = [int(m["log_time"]) for m in messages]
    assert rec.message_count == len(messages)
    assert (rec.start_ns, rec.end_ns) == ((min(times), max(times)) if times else (0, 0))
    schemas = {int(s["id"]): s for s in by_type.get("Schema", [])}
    channels = {int(c["id"]): c for c in by_type.get("Channel", [])}
    got = {c.id: c for c in rec.channels}
    assert sorted(got) == sorted(channels)
    for cid, c in channels.items():
        info = got[cid]
        assert (info.topic, info.message_encoding, info.metadata) == (
            c["topic"],
            c["message_encoding"],
            c["metadata"],
        )
        assert info.schema_id == int(c["schema_id"])
        if info.schema_id:
            s = schemas[info.schema_id]
            assert (info.schema_name, info.schema_encoding) == (s["name"], s["encoding"])
            assert list(info.schema_data) == [int(b) for b in s["data"]]
    attachments = by_type.get("Attachment", [])
    assert [(a.name, a.media_type, a.log_time_ns, a.create_time_ns) for a in rec.attachments] == [
        (a["name"], a["media_type"], int(a["log_time"]), int(a["create_time"])) for a in attachments
    ]
    for a in attachments:
        assert list(rec.attachment(a["name"])) == [int(b) for b in a["data"]]
    assert list(rec.metadata_records) == [
        (m["name"], m["metadata"]) for m in by_type.get("Metadata", [])
    ]
    assert rec.check() is None
