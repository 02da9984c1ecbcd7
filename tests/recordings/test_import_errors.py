"""Inputs that must not fool `modescope import`: one clear error, and nothing changed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from import_helpers import CMAP, RATES, T0, write_source

from recordings import (
    ArchiveError,
    ChannelMapError,
    MissingChannelError,
    NoDataError,
    NotAFrameFileError,
    OverlappingSourcesError,
    RecordingError,
    SampleRateError,
    import_archive,
)
from recordings.importers import read_channel_map
from server.cli import main

OLD = b"an older recording that must survive a failed import"


@pytest.fixture
def out(tmp_path: Path) -> Path:
    p = tmp_path / "rec.mcap"
    p.write_bytes(OLD)
    return p


def _run(sources: list[Path], out: Path, **kw: object) -> None:
    import_archive(sources, out, suspension="WE", sample_rate_hz=50, **kw)  # type: ignore[arg-type]


def _untouched(out: Path) -> None:
    assert out.read_bytes() == OLD
    assert sorted(p.name for p in out.parent.iterdir() if p.name.startswith(".")) == []


def test_every_error_is_a_recording_error_and_a_builtin() -> None:
    for cls in (NotAFrameFileError, NoDataError, SampleRateError, OverlappingSourcesError):
        assert issubclass(cls, ArchiveError)
        assert issubclass(cls, ValueError)
    assert issubclass(MissingChannelError, LookupError)
    assert issubclass(ArchiveError, RecordingError)


def test_missing_channel_names_the_file_and_the_channel(tmp_path: Path, out: Path) -> None:
    cmap = dict(CMAP)
    cmap["xLvdt"] = "V1:Sa_WE_F0_LVDT_X_50Hz"  # a typo of the real name
    src = write_source(tmp_path / "a.gwf", T0, T0 + 4)
    with pytest.raises(MissingChannelError) as err:
        _run([src], out, channels=cmap)
    text = str(err.value)
    assert str(src) in text
    assert "V1:Sa_WE_F0_LVDT_X_50Hz" in text
    assert "closest: V1:Sa_WE_F0_LVDT_X_500Hz" in text
    _untouched(out)


def test_one_file_lacking_a_channel_is_named(tmp_path: Path, out: Path) -> None:
    a = write_source(tmp_path / "a.h5", T0, T0 + 4)
    partial = {k: v for k, v in CMAP.items() if k != "tyCorr"}
    b = write_source(tmp_path / "b.h5", T0 + 4, T0 + 8, cmap=partial)
    with pytest.raises(MissingChannelError, match=r"b\.h5: no channel V1:Sa_WE_F0_COIL_TY_500Hz"):
        _run([a, b], out)
    _untouched(out)


@pytest.mark.parametrize(
    ("name", "content", "match"),
    [
        ("notes.gwf", b"hello, not a frame", r"notes\.gwf: not a GWF file"),
        ("data.h5", b"IGWD\x00\x00\x00\x00", r"data\.h5: not a HDF5 file .*GWF"),
        ("picture.png", b"\x89PNG\r\n\x1a\n", r"picture\.png: not a frame \(\.gwf\)"),
        (
            "broken.gwf",
            b"IGWD" + b"\x00" * 60,
            r"broken\.gwf: not a GWF file \(no frame file header",
        ),
        ("bad.npz", b"PK\x03\x04garbage", r"bad\.npz: not a readable \.npz file"),
        ("table.csv", b"time,a\n1,2\n", r"table\.csv: a CSV source needs a header row"),
    ],
)
def test_not_a_frame_file(tmp_path: Path, out: Path, name: str, content: bytes, match: str) -> None:
    src = tmp_path / name
    src.write_bytes(content)
    with pytest.raises(NotAFrameFileError, match=match):
        _run([src], out)
    _untouched(out)


@pytest.mark.parametrize("keep", [40, 2000, 0.5, -1])
def test_a_frame_file_cut_short_is_refused_before_lalframe_sees_it(
    tmp_path: Path, out: Path, keep: float
) -> None:
    """LALFrame segfaults on these; the importer must refuse them first."""
    whole = write_source(tmp_path / "whole.gwf", T0, T0 + 4).read_bytes()
    n = round(keep * len(whole)) if isinstance(keep, float) else keep
    cut = tmp_path / "cut.gwf"
    cut.write_bytes(whole[:n] + (b"\x00" * 2000 if keep == 40 else b""))
    with pytest.raises(NotAFrameFileError, match=r"cut\.gwf: truncated or damaged GWF file"):
        _run([cut], out)
    _untouched(out)


def test_rate_that_does_not_divide_into_the_target(tmp_path: Path, out: Path) -> None:
    rates = dict(RATES, zLvdt=256.0)
    src = write_source(tmp_path / "a.gwf", T0, T0 + 4, rates=rates)
    with pytest.raises(SampleRateError) as err:
        _run([src], out)
    text = str(err.value)
    assert "a.gwf: channel V1:Sa_WE_F0_LVDT_Z_500Hz at 256 Hz" in text
    assert "target 50 Hz" in text
    assert "64" in text  # a rate that does divide 256 Hz, offered instead
    _untouched(out)


def test_a_channel_slower_than_the_target_is_refused(tmp_path: Path, out: Path) -> None:
    src = write_source(tmp_path / "a.gwf", T0, T0 + 4)
    with pytest.raises(SampleRateError, match="at 100 Hz: the rate is not an integer multiple"):
        import_archive([src], out, suspension="WE", sample_rate_hz=200)
    _untouched(out)


def test_overlapping_files_name_both_and_the_span(tmp_path: Path, out: Path) -> None:
    a = write_source(tmp_path / "a.gwf", T0, T0 + 16)
    b = write_source(tmp_path / "b.gwf", T0 + 8, T0 + 24)
    with pytest.raises(OverlappingSourcesError) as err:
        _run([b, a], out)
    text = str(err.value)
    assert f"{a} and {b} both hold GPS 1400000008 to 1400000016" in text
    _untouched(out)


def test_the_same_file_twice_overlaps(tmp_path: Path, out: Path) -> None:
    a = write_source(tmp_path / "a.h5", T0, T0 + 4)
    with pytest.raises(OverlappingSourcesError, match="both hold GPS 1400000000 to 1400000004"):
        _run([a, a], out)
    _untouched(out)


def test_a_window_with_no_data_names_the_span(tmp_path: Path, out: Path) -> None:
    a = write_source(tmp_path / "a.gwf", T0, T0 + 8)
    with pytest.raises(NoDataError) as err:
        _run([a], out, gps_start=T0 + 100, gps_end=T0 + 200)
    text = str(err.value)
    assert "GPS 1400000100 to 1400000200: no sample where every mapped channel has data" in text
    assert "xLvdt (V1:Sa_WE_F0_LVDT_X_500Hz) covers 1400000000-1400000008" in text
    _untouched(out)


def test_channels_that_never_overlap_are_no_data(tmp_path: Path, out: Path) -> None:
    names = list(CMAP.values())
    arrays = {c: np.ones(400) for c in names}
    arrays[CMAP["xLvdt"]][:200] = np.nan  # xLvdt only in the second half
    arrays[CMAP["xCorr"]][200:] = np.nan  # xCorr only in the first
    np.savez(tmp_path / "a.npz", gps_start=float(T0), sample_rate_hz=50.0, **arrays)
    with pytest.raises(
        NoDataError, match=r"xLvdt \(V1:Sa_WE_F0_LVDT_X_500Hz\) covers 1400000004-1400000008"
    ):
        _run([tmp_path / "a.npz"], out)
    _untouched(out)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('xLvdt = "V1:A"\n', "topic lvdt needs every field; zLvdt, tyLvdt not mapped"),
        (
            'xLvdt = "V1:A"\nzLvdt = "V1:B"\ntyLvdt = "V1:C"\nfoo = "V1:D"\n',
            "'foo' is not a signal",
        ),
        (
            'xLvdt = "V1:A"\nzLvdt = "V1:A"\ntyLvdt = "V1:C"\n',
            "V1:A is mapped to both xLvdt and zLvdt",
        ),
        ("xLvdt = 3\n", "xLvdt must be a channel name in quotes"),
        ("xLvdt = \n", "not a TOML channel map"),
        ("", "maps no signal"),
    ],
)
def test_bad_channel_maps(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "map.toml"
    p.write_text(text)
    with pytest.raises(ChannelMapError, match=match) as err:
        read_channel_map(p)
    assert str(p) in str(err.value)


def test_a_bad_pattern_is_named(tmp_path: Path, out: Path) -> None:
    with pytest.raises(ChannelMapError, match="placeholders"):
        _run([tmp_path / "x.gwf"], out, pattern="V1:{site}_{dof}")
    with pytest.raises(ChannelMapError, match="same channel to several signals"):
        _run([tmp_path / "x.gwf"], out, pattern="V1:{suspension}_LVDT")


def test_cli_reports_one_line_and_exit_1(
    tmp_path: Path, out: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "notes.gwf"
    src.write_text("not a frame")
    rc = main(["import", str(src), "--suspension", "WE", "-o", str(out)])
    assert rc == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"modescope import: error: {src}: not a GWF file (first bytes b'not ')"]
    _untouched(out)


def test_a_failure_while_writing_leaves_no_partial_file(
    tmp_path: Path, out: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from recordings import RecordingWriter

    src = write_source(tmp_path / "a.gwf", T0, T0 + 4)
    calls = {"n": 0}
    real = RecordingWriter.write_block

    def failing(self: RecordingWriter, t0_ns: int, signals: object) -> None:
        calls["n"] += 1
        real(self, t0_ns, signals)  # type: ignore[arg-type]
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(RecordingWriter, "write_block", failing)
    with pytest.raises(OSError, match="No space left"):
        _run([src], out)
    assert calls["n"] == 1
    _untouched(out)
