"""Archive files of other shapes: HDF5 layouts, GWF versions, two suspensions in one file.

Oracle for the layouts: the same samples written in gwpy's own TimeSeriesDict layout and
imported; every other layout must give the very same recording, sample for sample.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from import_helpers import CMAP, RATES, SIGNALS, T0, signal, write_source

from recordings import TimingWarning, import_archive, open_recording
from recordings.errors import ChannelMapError, MissingChannelError, NotAFrameFileError
from recordings.importers import channel_map_from_pattern

FS = 50.0


def _samples(path: Path) -> tuple[np.ndarray, np.ndarray]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TimingWarning)
        return open_recording(path).read(SIGNALS)


def _import(src: Path, out: Path, **kw: object) -> tuple[np.ndarray, np.ndarray]:
    import_archive([src], out, suspension=kw.pop("suspension", "WE"), sample_rate_hz=FS, **kw)  # type: ignore[arg-type]
    return _samples(out)


@pytest.fixture(scope="module")
def oracle(tmp_path_factory: pytest.TempPathFactory) -> tuple[np.ndarray, np.ndarray]:
    d = tmp_path_factory.mktemp("oracle")
    return _import(write_source(d / "tsd.h5", T0, T0 + 8), d / "tsd.mcap")


def _series(sig: str) -> tuple[float, np.ndarray]:
    fs = RATES[sig]
    return fs, signal(sig, T0 + np.arange(round(8 * fs)) / fs)


def test_gwpy_timeseries_in_groups_import_alike(
    tmp_path: Path, oracle: tuple[np.ndarray, np.ndarray]
) -> None:
    from gwpy.timeseries import TimeSeries

    src = tmp_path / "grouped.h5"
    for k, (sig, ch) in enumerate(CMAP.items()):
        fs, x = _series(sig)
        ts = TimeSeries(x, t0=T0, sample_rate=fs, name=ch, channel=ch)
        # each channel in its own group, found by the dataset's channel attribute
        ts.write(str(src), format="hdf5", path=f"run/{k}/data", append=k > 0)
    t, y = _import(src, tmp_path / "o.mcap")
    np.testing.assert_array_equal(t, oracle[0])
    np.testing.assert_array_equal(y, oracle[1])


def test_ligo_channel_per_dataset_layout_imports(
    tmp_path: Path, oracle: tuple[np.ndarray, np.ndarray]
) -> None:
    import h5py

    src = tmp_path / "ligo.hdf5"
    with h5py.File(src, "w") as f:
        f.create_group("meta").create_dataset("GPSstart", data=T0)
        for sig, ch in CMAP.items():
            fs, x = _series(sig)
            # GWOSC's attributes (strain/Strain): Xstart, Xspacing; the dataset's path is
            # the channel's name
            ds = f.create_dataset(ch, data=x.astype(np.float32).astype(np.float64))
            ds.attrs["Xstart"] = float(T0)
            ds.attrs["Xspacing"] = 1.0 / fs
            ds.attrs["Npoints"] = x.size
    t, y = _import(src, tmp_path / "o.mcap")
    np.testing.assert_array_equal(t, oracle[0])
    np.testing.assert_allclose(y, oracle[1], atol=1e-6)  # the float32 round trip


def test_an_hdf5_file_of_another_layout_names_the_layouts_read(tmp_path: Path) -> None:
    import h5py

    src = tmp_path / "table.h5"
    with h5py.File(src, "w") as f:
        f.create_dataset("time", data=np.arange(10.0))
        f.create_dataset("lvdt_x", data=np.zeros(10))
    with pytest.raises(NotAFrameFileError) as err:
        _import(src, tmp_path / "o.mcap")
    text = str(err.value)
    assert "table.h5" in text
    assert "lvdt_x, time" in text
    assert "'x0' and 'dx'" in text
    assert "'Xstart' and 'Xspacing'" in text
    assert not (tmp_path / "o.mcap").exists()


def test_a_gwf_file_of_another_version_names_the_version_read(tmp_path: Path) -> None:
    src = write_source(tmp_path / "old.gwf", T0, T0 + 2)
    data = bytearray(src.read_bytes())
    data[5] = 6  # the header's frame format version (LIGO-T970130)
    src.write_bytes(bytes(data))
    with pytest.raises(
        NotAFrameFileError, match=r"old\.gwf: frame format version 6; .* reads GWF version 8 only"
    ):
        _import(src, tmp_path / "o.mcap")
    assert not (tmp_path / "o.mcap").exists()


def test_a_file_of_two_suspensions_imports_the_one_asked_for(tmp_path: Path) -> None:
    ne = channel_map_from_pattern("NE")
    both = {**CMAP, **{f"ne_{s}": c for s, c in ne.items()}}
    # NE's channels carry WE's signals scaled by 3: an import of NE must read those
    src = tmp_path / "both.h5"
    from gwpy.timeseries import TimeSeries, TimeSeriesDict

    d = TimeSeriesDict()
    for key, ch in both.items():
        sig = key.removeprefix("ne_")
        fs, x = _series(sig)
        d[ch] = TimeSeries(x * (3.0 if key.startswith("ne_") else 1.0), t0=T0, sample_rate=fs)
    d.write(str(src), format="hdf5", overwrite=True)
    _, we = _import(src, tmp_path / "we.mcap")
    _, ne_data = _import(src, tmp_path / "ne.mcap", suspension="NE")
    np.testing.assert_allclose(ne_data, 3.0 * we, rtol=1e-12, atol=1e-12)
    rec = open_recording(tmp_path / "ne.mcap")
    assert rec.suspensions == ("NE",)


def test_a_map_of_two_suspensions_is_refused(tmp_path: Path) -> None:
    src = write_source(tmp_path / "a.h5", T0, T0 + 2)
    ne = channel_map_from_pattern("NE")
    mixed = {**CMAP, "zLvdt": ne["zLvdt"]}
    with pytest.raises(
        ChannelMapError, match=rf"zLvdt = {ne['zLvdt']} does not name suspension WE"
    ):
        _import(src, tmp_path / "o.mcap", channels=mixed)
    assert not (tmp_path / "o.mcap").exists()
    # the user's own names, none carrying the suspension's: accepted
    own = {sig: f"X1:CHAN_{k}" for k, sig in enumerate(CMAP)}
    with pytest.raises(MissingChannelError, match="no channel X1:CHAN_0"):
        _import(src, tmp_path / "o.mcap", channels=own)
