"""CSV and NPZ sources, channel maps and the `modescope import` command line."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from import_helpers import CMAP, SIGNALS, T0, write_source

from recordings import TimingWarning, import_archive, open_recording
from recordings.importers import channel_map_from_pattern, read_channel_map
from server.cli import main

UNIX_OFFSET_NS = (315_964_800 - 18) * 1_000_000_000


def _read(path: Path) -> tuple[np.ndarray, np.ndarray]:
    rec = open_recording(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TimingWarning)
        t_s, data = rec.read(SIGNALS)
    return rec.start_ns + np.round(t_s * 1e9).astype(np.int64), data


def test_npz_at_the_target_rate_is_copied_exactly(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    names = list(CMAP.values())
    values = {c: rng.standard_normal(500) * 10.0 ** rng.integers(-7, 2) for c in names}
    np.savez(tmp_path / "s.npz", gps_start=T0 + 0.5, sample_rate_hz=50.0, **values)
    import_archive([tmp_path / "s.npz"], tmp_path / "o.mcap", suspension="WE", sample_rate_hz=50)
    t_ns, data = _read(tmp_path / "o.mcap")
    expected_t = (T0 * 10**9 + 500_000_000 + np.arange(500) * 20_000_000) + UNIX_OFFSET_NS
    np.testing.assert_array_equal(t_ns, expected_t)
    for i, sig in enumerate(SIGNALS):
        np.testing.assert_array_equal(data[i], values[CMAP[sig]])


def test_npz_with_a_rate_and_start_per_channel(tmp_path: Path) -> None:
    names = list(CMAP.values())
    rates = np.array([50.0 if "COIL" in c else 100.0 for c in names])
    starts = np.array([float(T0) if "COIL" in c else T0 + 1.0 for c in names])
    arrays = {
        c: np.full(int(4 * r), 1.0 + k) for k, (c, r) in enumerate(zip(names, rates, strict=True))
    }
    np.savez(
        tmp_path / "s.npz",
        channels=np.array(names),
        gps_start=starts,
        sample_rate_hz=rates,
        **arrays,
    )
    r = import_archive(
        [tmp_path / "s.npz"], tmp_path / "o.mcap", suspension="WE", sample_rate_hz=50
    )
    # coils 50 Hz over [T0, T0+4); LVDTs 100 Hz over [T0+1, T0+5) less 0.2 s filter reach
    assert (r.gps_start, r.gps_end) == ("1400000001.2", "1400000004")
    _, data = _read(tmp_path / "o.mcap")
    for i, sig in enumerate(SIGNALS):
        # a constant passes the low-pass filter unchanged (unit DC gain)
        np.testing.assert_allclose(data[i], 1.0 + names.index(CMAP[sig]), rtol=1e-12)


def test_csv_with_empty_cells_keeps_the_gap(tmp_path: Path) -> None:
    src = tmp_path / "s.csv"
    t = T0 + np.arange(300) / 50
    cols = {c: np.sin(0.1 * np.arange(300) + k) for k, c in enumerate(CMAP.values())}
    lines = ["gps_time," + ",".join(cols)]
    for j in range(300):
        cells = [
            "" if 100 <= j < 150 and c == CMAP["zLvdt"] else repr(float(v[j]))
            for c, v in cols.items()
        ]
        lines.append(f"{t[j]:.2f}," + ",".join(cells))
    # rows 200..219 missing altogether: a step of 21 periods in the time column
    del lines[1 + 200 : 1 + 220]
    src.write_text("\n".join(lines) + "\n")
    r = import_archive([src], tmp_path / "o.mcap", suspension="WE", sample_rate_hz=50)
    t_ns, data = _read(tmp_path / "o.mcap")
    idx = np.round((t_ns - UNIX_OFFSET_NS - T0 * 10**9) / 20_000_000).astype(int)
    np.testing.assert_array_equal(idx, [*range(100), *range(150, 200), *range(220, 300)])
    for i, sig in enumerate(SIGNALS):
        np.testing.assert_array_equal(data[i], cols[CMAP[sig]][idx])
    assert r.gaps == (("1400000002", "1400000003"), ("1400000004", "1400000004.4"))


def test_csv_that_is_not_evenly_sampled(tmp_path: Path) -> None:
    from recordings import ArchiveError

    src = tmp_path / "s.csv"
    rows = [
        f"{T0 + k * 0.02 + (0.006 if k == 7 else 0):.3f}," + ",".join(["1"] * 6) for k in range(20)
    ]
    src.write_text("gps_time," + ",".join(CMAP.values()) + "\n" + "\n".join(rows) + "\n")
    with pytest.raises(ArchiveError, match=r"s\.csv: gps_time is not evenly sampled at row 8"):
        import_archive([src], tmp_path / "o.mcap", suspension="WE", sample_rate_hz=50)


def test_pattern_gives_every_signal_of_the_suspension() -> None:
    m = channel_map_from_pattern("NE")
    assert m["xLvdt"] == "V1:Sa_NE_F0_LVDT_X_500Hz"
    assert m["tyCorr"] == "V1:Sa_NE_F0_COIL_TY_500Hz"
    assert list(m) == SIGNALS
    acc = channel_map_from_pattern("NE", "K1:{suspension}-{kind}_{dof}", accelerometers=True)
    assert acc["zAcc"] == "K1:NE-ACC_Z"
    assert len(acc) == 9


def test_cli_with_a_channel_map_and_a_directory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    names = {sig: f"V1:SIG_{k}_500Hz" for k, sig in enumerate(SIGNALS)}
    data = tmp_path / "frames"
    data.mkdir()
    write_source(data / "b.gwf", T0 + 8, T0 + 16, cmap=names)
    write_source(data / "a.gwf", T0, T0 + 8, cmap=names)
    (data / "README.txt").write_text("not a source; skipped by suffix")
    cmap = tmp_path / "map.toml"
    cmap.write_text("".join(f'{s} = "{c}"\n' for s, c in names.items()))
    assert read_channel_map(cmap) == names
    out = tmp_path / "rec.mcap"
    args = ["import", str(data), "--channels", str(cmap), "--suspension", "WE"]
    rc = main([*args, "--rate", "50", "--excitation", "xCorr", "-o", str(out)])
    assert rc == 0, capsys.readouterr().err
    text = capsys.readouterr().out
    assert f"wrote {out}: 780 samples per signal at 50 Hz" in text
    assert (
        "GPS 1400000000.2 to 1400000015.8 (UTC 2024-05-17T16:53:02Z to 2024-05-17T16:53:17Z)"
        in text
    )
    assert "xCorr 100 Hz" in text
    assert "xLvdt 500 Hz" in text
    rec = open_recording(out)
    assert rec.metadata["excitation"] == "xCorr"
    assert json.loads(rec.metadata["source_channels"]) == names
    assert [Path(f).name for f in json.loads(rec.metadata["source_files"])] == ["a.gwf", "b.gwf"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
