"""`import_archive`: GWF and HDF5 files written by gwpy, checked sample by sample.

Three files given out of order: two that touch (joined, no edge inside) and one after an
8 s gap; coils at 100 Hz and LVDTs at 500 Hz, decimated to 50 Hz. Oracles: the
band-limited part of the known signals (the anti-aliasing filter must remove a tone
above 25 Hz), scipy's `resample_poly` with its default filter, and the GPS-UTC offset of
the IERS leap-second table.
"""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from import_helpers import CMAP, RATES, SIGNALS, T0, signal, slow, write_source
from scipy.signal import resample_poly

from recordings import TimingWarning, import_archive, open_recording
from recordings.importers import gps_utc_offset_ns

ROOT = Path(__file__).resolve().parents[2]
FS = 50.0
EDGE = 10  # output samples the filter needs on either side of a decimated sample
# GPS 1400000000 is 2024-05-17T16:53:02Z: Unix = GPS + 315964800 - 18 leap seconds.
UNIX_T0_NS = (T0 + 315_964_800 - 18) * 1_000_000_000


def _read(path: Path) -> tuple[np.ndarray, np.ndarray, object]:
    rec = open_recording(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TimingWarning)  # the gap is expected
        t_s, data = rec.read(SIGNALS)
    t_ns = rec.start_ns + np.round(t_s * 1e9).astype(np.int64)
    return t_ns, data, rec


@pytest.fixture(scope="module", params=["gwf", "hdf5"])
def imported(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict:
    d = tmp_path_factory.mktemp(request.param)
    ext = ".gwf" if request.param == "gwf" else ".h5"
    a = write_source(d / f"a{ext}", T0, T0 + 16)
    b = write_source(d / f"b{ext}", T0 + 16, T0 + 32)
    c = write_source(d / f"c{ext}", T0 + 40, T0 + 56)
    out = d / "rec.mcap"
    fractions: list[float] = []
    result = import_archive(
        [c, a, b], out, suspension="WE", sample_rate_hz=FS, progress=fractions.append
    )
    t_ns, data, rec = _read(out)
    return {"result": result, "t_ns": t_ns, "data": data, "rec": rec, "progress": fractions}


def _expected_grid() -> np.ndarray:
    """GPS ns of the samples written: each run less the filter's reach at both ends."""
    step = 20_000_000
    runs = [(T0, T0 + 32), (T0 + 40, T0 + 56)]
    n = [
        np.arange(round(a * FS) + EDGE, round(b * FS) - EDGE, dtype=np.int64) * step
        for a, b in runs
    ]
    return np.concatenate(n)


def test_timestamps_are_the_utc_grid_with_the_gap_kept(imported: dict) -> None:
    gps = _expected_grid()
    t_ns = imported["t_ns"]
    assert imported["rec"].start_ns == UNIX_T0_NS + EDGE * 20_000_000
    np.testing.assert_array_equal(t_ns, gps + (UNIX_T0_NS - T0 * 1_000_000_000))
    # nothing between the runs: the 8 s without data stays empty, never bridged
    rel = (t_ns - UNIX_T0_NS) / 1e9
    assert not np.any((rel > 31.8) & (rel < 40.2))
    report = imported["rec"].timing_report(SIGNALS)
    assert report.count("gap") == 2  # one per topic


def test_samples_are_the_band_limited_signal(imported: dict) -> None:
    gps_s = _expected_grid() / 1e9
    data = imported["data"]
    for i, sig in enumerate(SIGNALS):
        err = np.abs(data[i] - slow(sig, gps_s))
        # a 0.3-amplitude tone at 35-90 Hz, attenuated by the Kaiser FIR (~-55 dB), is
        # all that remains; without the filter it would alias at full amplitude
        assert err.max() < 1.5e-3, (sig, err.max())
        raw = np.abs(data[i] - signal(sig, gps_s)).max()
        assert raw > 0.1, (sig, raw)


def test_samples_equal_scipy_resample_poly_on_the_joined_source(imported: dict) -> None:
    """Files that touch are joined before filtering: no edge at GPS T0 + 16."""
    t_ns, data = imported["t_ns"], imported["data"]
    n_first = (32 * 50) - 2 * EDGE
    for i, sig in enumerate(SIGNALS):
        fs = RATES[sig]
        q = round(fs / FS)
        t = T0 + np.arange(round(32 * fs)) / fs
        oracle = resample_poly(signal(sig, t), 1, q)[EDGE : EDGE + n_first]
        np.testing.assert_allclose(data[i, :n_first], oracle, rtol=0, atol=1e-12)
    assert t_ns.size == n_first + 16 * 50 - 2 * EDGE


def test_provenance_in_the_session_record(imported: dict) -> None:
    meta = imported["rec"].metadata
    result = imported["result"]
    kind = "hdf5" if str(result.path.parent.name).startswith("hdf5") else "gwf"
    assert meta["suspension"] == "WE"
    assert meta["sample_rate_hz"] == "50"
    names = json.loads(meta["source_files"])
    assert [Path(n).stem for n in names] == ["c", "a", "b"]
    assert json.loads(meta["source_channels"]) == CMAP
    rates = json.loads(meta["source_sample_rates_hz"])
    assert rates == {s: [RATES[s]] for s in SIGNALS}
    assert meta["source_formats"] == kind
    assert meta["source_gps_start"] == "1400000000.2"
    assert meta["source_gps_end"] == "1400000055.8"
    assert json.loads(meta["source_gaps_gps"]) == [["1400000031.8", "1400000040.2"]]
    assert "gwpy 4.1.0" in meta["importer"]
    assert "lalsuite" in meta["importer"]
    assert result.gaps == (("1400000031.8", "1400000040.2"),)
    assert result.samples == imported["t_ns"].size


def test_progress_rises_to_one(imported: dict) -> None:
    p = imported["progress"]
    assert p == sorted(p)
    assert p[-1] == pytest.approx(1.0)
    assert len(p) >= 4


def test_gps_to_utc_counts_leap_seconds() -> None:
    # GPS 1000000000 = 2011-09-14T01:46:25Z (15 leap seconds then); 18 from 2017 on.
    assert gps_utc_offset_ns(1_000_000_000 * 10**9) == (315_964_800 - 15) * 10**9
    assert gps_utc_offset_ns(T0 * 10**9) == (315_964_800 - 18) * 10**9
    # the leap second of 2016-12-31 took effect at GPS 1167264017
    assert gps_utc_offset_ns(1_167_264_016 * 10**9) == (315_964_800 - 17) * 10**9
    assert gps_utc_offset_ns(1_167_264_018 * 10**9) == (315_964_800 - 18) * 10**9


def test_a_span_across_a_leap_second_is_refused(tmp_path: Path) -> None:
    from recordings import ArchiveError

    src = tmp_path / "leap.npz"
    names = list(CMAP.values())
    np.savez(
        src,
        channels=np.array(names),
        gps_start=1_167_264_000.0,
        sample_rate_hz=50.0,
        **{c: np.zeros(40 * 50) for c in names},
    )
    with pytest.raises(ArchiveError, match="leap second"):
        import_archive([src], tmp_path / "o.mcap", suspension="WE", sample_rate_hz=50)
    assert not (tmp_path / "o.mcap").exists()


def test_gps_window_crops_on_the_grid(tmp_path: Path) -> None:
    a = write_source(tmp_path / "a.gwf", T0, T0 + 16)
    out = tmp_path / "w.mcap"
    r = import_archive(
        [a], out, suspension="WE", sample_rate_hz=FS, gps_start=T0 + 2.01, gps_end=T0 + 5
    )
    assert (r.gps_start, r.gps_end) == ("1400000002.02", "1400000005")
    t_ns, data, rec = _read(out)
    assert t_ns[0] == UNIX_T0_NS + 2_020_000_000
    assert t_ns.size == 149
    assert rec.metadata["source_gps_start"] == "1400000002.02"
    # cropped after filtering: the samples are those of the whole import at those times
    import_archive([a], tmp_path / "all.mcap", suspension="WE", sample_rate_hz=FS)
    t_all, data_all, _ = _read(tmp_path / "all.mcap")
    k = int(np.searchsorted(t_all, t_ns[0]))
    np.testing.assert_array_equal(data, data_all[:, k : k + 149])


def test_single_precision_frames(tmp_path: Path) -> None:
    """Archives often store REAL4 channels; they import as float64 of the same values."""
    a = write_source(tmp_path / "a.gwf", T0, T0 + 8, dtype=np.float32)
    out = tmp_path / "f32.mcap"
    import_archive([a], out, suspension="WE", sample_rate_hz=FS)
    t_ns, data, _ = _read(out)
    gps_s = T0 + EDGE / FS + np.arange(t_ns.size) / FS
    for i, sig in enumerate(SIGNALS):
        # float32 rounding (6e-8 relative) on top of the filter's 1e-3
        assert np.abs(data[i] - slow(sig, gps_s)).max() < 1.5e-3


@pytest.mark.slow
def test_importing_does_not_load_gwpy_at_server_start() -> None:
    code = (
        "import sys, recordings, server.app, server.cli; server.cli.build_parser(); "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('gwpy', 'astropy', 'lal', 'h5py')]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
