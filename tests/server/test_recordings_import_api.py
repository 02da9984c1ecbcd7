"""``POST /api/recordings`` with frame files: converted into MCAP in a child process."""

from __future__ import annotations

import importlib.util
import os
import signal
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from recordings.importers import import_archive
from server.services.errors import InvalidInputError
from server.services.frame_import import convert_in_child
from server.services.sources import open_source
from server.settings import Settings

pytestmark = pytest.mark.slow


def _import_helpers() -> ModuleType:
    """tests/recordings/import_helpers.py: the gwpy-written sources of the import tests."""
    path = Path(__file__).parents[1] / "recordings" / "import_helpers.py"
    spec = importlib.util.spec_from_file_location("import_helpers", path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_h = _import_helpers()
CMAP, SIGNALS, T0, slow, write_source = _h.CMAP, _h.SIGNALS, _h.T0, _h.slow, _h.write_source


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    # a 20 s GWF of 6 channels at 100/500 Hz is ~0.4 MB
    return Settings(
        data_dir=tmp_path / "data", demo=False, worker="thread", max_upload_bytes=4_000_000
    )


def _stored_files(settings: Settings) -> list[str]:
    return sorted(p.name for p in (settings.data_dir / "recordings").iterdir())


def _upload(client: TestClient, path: Path, **fields: str) -> dict[str, Any]:
    with path.open("rb") as fh:
        r = client.post("/api/recordings", files={"file": (path.name, fh)}, data=fields)
    return {"status": r.status_code, "body": r.json()}


def test_a_gwf_upload_is_the_recording_the_importer_writes(
    client: TestClient, settings: Settings, tmp_path: Path
) -> None:
    src = write_source(tmp_path / "V-WE-1400000000-20.gwf", T0, T0 + 20)
    r = _upload(client, src, suspension="WE", rate="50")
    assert r["status"] == 201, r
    summary = r["body"]
    assert summary["suspension"] == "WE"
    assert summary["sample_rate_hz"] == 50.0
    assert summary["file"].endswith(".mcap")
    assert summary["metadata"]["suspension"] == "WE"
    assert client.get(f"/api/recordings/{summary['id']}").json() == summary
    # oracle: the same file through import_archive in this process
    direct = tmp_path / "direct.mcap"
    import_archive([src], direct, suspension="WE", sample_rate_hz=50)
    stored = open_source(settings.data_dir / "recordings" / summary["file"])
    t, data = stored.read(SIGNALS, 0, stored.duration_s + 1)
    t0, data0 = open_source(direct).read(SIGNALS, 0, 21)
    # the importer drops 10 samples (0.2 s) at each end of a piece, where its FIR runs off
    assert data.shape == (len(SIGNALS), 980)
    np.testing.assert_array_equal(t, t0)
    np.testing.assert_array_equal(data, data0)
    # and the samples are the band-limited signals written (the importer's own bound)
    gps = T0 + 0.2 + np.arange(980) / 50.0
    for i, sig in enumerate(SIGNALS):
        assert np.abs(data[i] - slow(sig, gps)).max() < 1.5e-3, sig
    assert not [n for n in _stored_files(settings) if n.startswith(".")]


def test_the_channel_map_form_field_is_used(client: TestClient, tmp_path: Path) -> None:
    renamed = {s: c.replace("V1:Sa_WE", "V1:Custom") for s, c in CMAP.items()}
    src = write_source(tmp_path / "custom.gwf", T0, T0 + 4, cmap=renamed)
    toml = "\n".join(f'{s} = "{c}"' for s, c in renamed.items())
    assert _upload(client, src, suspension="WE")["status"] == 422  # built-in pattern: missing
    r = _upload(client, src, suspension="WE", rate="25", channels=toml)
    assert r["status"] == 201, r
    assert r["body"]["sample_rate_hz"] == 25.0
    assert r["body"]["duration_s"] == pytest.approx(4.0 - 2 * 10 / 25)  # 10 samples off each end


@pytest.mark.parametrize(
    ("fields", "needle"),
    [
        ({}, "suspension"),
        ({"suspension": "WE", "rate": "fast"}, "rate"),
        ({"suspension": "WE", "rate": "-5"}, "rate"),
        ({"suspension": "WE", "channels": "xLvdt = 3"}, "channels"),
        ({"suspension": "WE", "channels": "= ="}, "channels"),
    ],
)
def test_bad_form_fields_are_a_422_naming_the_field(
    client: TestClient, settings: Settings, tmp_path: Path, fields: dict[str, str], needle: str
) -> None:
    src = tmp_path / "x.csv"
    src.write_text("t,a\n0,1\n")
    before = _stored_files(settings)
    r = _upload(client, src, **fields)
    assert r["status"] == 422, r
    assert needle in r["body"]["detail"]
    assert _stored_files(settings) == before


def test_a_malformed_gwf_is_a_422_naming_the_file_and_nothing_is_stored(
    client: TestClient, settings: Settings, tmp_path: Path
) -> None:
    good = write_source(tmp_path / "good.gwf", T0, T0 + 4)
    assert _upload(client, good, suspension="WE")["status"] == 201
    before = _stored_files(settings)
    listed = client.get("/api/recordings").json()
    raw = good.read_bytes()
    for name, content in (
        ("garbage.gwf", b"IGWD\x00" + bytes(range(256)) * 40),
        ("cut.gwf", raw[: len(raw) // 2]),
    ):
        bad = tmp_path / name
        bad.write_bytes(content)
        r = _upload(client, bad, suspension="WE")
        assert r["status"] == 422, r
        assert name in r["body"]["detail"]
        assert _stored_files(settings) == before
        assert client.get("/api/recordings").json() == listed


def _segfault(*_args: object) -> None:
    """A child body that dies of SIGSEGV, as LALFrame does on some malformed GWF files."""
    os.kill(os.getpid(), signal.SIGSEGV)


def test_a_crashing_reader_becomes_a_422_naming_the_file(tmp_path: Path) -> None:
    # a child killed by a signal (as LALFrame's segfault kills it) must not be a 500
    crash = tmp_path / "crash.npz"
    crash.write_bytes(b"x")
    with pytest.raises(InvalidInputError, match=r"crash\.npz.*crashed \(signal"):
        convert_in_child(
            crash,
            tmp_path / "o.mcap",
            filename="crash.npz",
            suspension="WE",
            rate_hz=50.0,
            channels=None,
            worker=_segfault,
        )
    assert not (tmp_path / "o.mcap").exists()
