"""GWF files through gwpy (LALFrame), HDF5 files through h5py, and GPS to UTC.

HDF5 files are read in gwpy's and LIGO's layouts (:data:`HDF5_LAYOUTS`).

The only module of :mod:`recordings` that imports gwpy, lalsuite or h5py (the optional
``frames`` extra), and it does so inside its functions: ``import recordings`` (and the
server) never pays for them.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from datetime import UTC, datetime
from functools import cache
from importlib.metadata import version
from pathlib import Path
from typing import Any, Final

import numpy as np

from ..errors import ArchiveError, MissingChannelError, NotAFrameFileError

__all__ = [
    "HDF5_LAYOUTS",
    "backend_versions",
    "check_channels",
    "check_gwf",
    "gps_utc_offset_ns",
    "list_channels",
    "read_series",
]

_GWF_VERSION = 8
_INSTALL = "install the frames extra: pip install 'modescope[frames]'"


def _gwpy() -> Any:
    try:
        from gwpy.timeseries import TimeSeriesDict
    except ImportError as exc:
        raise ArchiveError(f"reading frame and HDF5 files needs gwpy ({exc}); {_INSTALL}") from None
    return TimeSeriesDict


def backend_versions() -> str:
    """Return the versions of gwpy and lalsuite in use, for the provenance record."""
    return f"gwpy {version('gwpy')}, lalsuite {version('lalsuite')}"


@cache
def _offset_ns(gps_s: int) -> int:
    try:
        from gwpy.time import from_gps
    except ImportError as exc:
        raise ArchiveError(f"GPS to UTC needs gwpy ({exc}); {_INSTALL}") from None
    utc: datetime = from_gps(gps_s)
    unix_s = round((utc.replace(tzinfo=UTC) - datetime(1970, 1, 1, tzinfo=UTC)).total_seconds())
    return (unix_s - gps_s) * 1_000_000_000


def gps_utc_offset_ns(gps_ns: int) -> int:
    """Return Unix time minus GPS time at a GPS instant, ns.

    ``unix_ns = gps_ns + gps_utc_offset_ns(gps_ns)``. The offset is the GPS epoch
    (315 964 800 s) less the leap seconds in force at that instant, as gwpy's
    ``from_gps`` (astropy's UTC scale and its leap-second table) counts them: 18 s from
    2017-01-01 on.
    """
    return _offset_ns(gps_ns // 1_000_000_000)


def check_gwf(path: Path) -> None:
    """Check a frame file's header and, for format version 8, that it is complete.

    LALFrame (FrameL) crashes the process on a frame file cut short or with a damaged
    header (measured: segmentation fault in ``get_channel_names``), so these are checked
    here first, from the frame specification (LIGO-T970130): the 40-byte file header
    with its word sizes and byte-order markers, and the ``FrEndOfFile`` structure whose
    ``nBytes`` (the 8 bytes 28 from the end) is the file's length.

    Raises
    ------
    NotAFrameFileError
        Naming the file and what is wrong.
    """
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(40)
        f.seek(max(0, size - 32))
        tail = f.read(32)
    if len(head) < 40 or head[:5] != b"IGWD\0" or head[7:12] != bytes([2, 4, 8, 4, 8]):
        raise NotAFrameFileError(f"{path}: not a GWF file (no frame file header)")
    order = {b"\x34\x12": "<", b"\x12\x34": ">"}.get(head[12:14])
    if order is None:
        raise NotAFrameFileError(f"{path}: not a GWF file (bad byte-order marker)")
    version = head[5]
    if version != _GWF_VERSION:
        raise NotAFrameFileError(
            f"{path}: frame format version {version}; this importer reads GWF version "
            f"{_GWF_VERSION} only (the version LALFrame writes); convert the file to "
            f"version {_GWF_VERSION} first, e.g. with FrameL's FrCopy"
        )
    n_bytes = int.from_bytes(tail[4:12], "little" if order == "<" else "big")
    if len(tail) < 32 or n_bytes != size:
        raise NotAFrameFileError(
            f"{path}: truncated or damaged GWF file: {size} bytes, and no end-of-file "
            "record giving that length at its end"
        )


#: The HDF5 layouts read: a dataset per channel, anywhere in the file, whose attributes
#: give its GPS start and sample spacing in seconds.
HDF5_LAYOUTS: Final = (
    ("gwpy TimeSeries/TimeSeriesDict", "x0", "dx"),
    ("LIGO/GWOSC (e.g. strain/Strain)", "Xstart", "Xspacing"),
)
_HDF5_SUPPORTED = (
    "a dataset per channel with its GPS start and sample spacing (s) as attributes: "
    + "; ".join(f"{name}: {t0!r} and {dt!r}" for name, t0, dt in HDF5_LAYOUTS)
)


def _hdf5_catalogue(path: Path) -> tuple[dict[str, tuple[str, float, float]], list[str]]:
    """Return the file's channels and the datasets of no supported layout.

    Channels map name -> (dataset, gps_start_s, spacing_s).
    A channel is known by its dataset's path (``grp/V1:X``, no leading ``/``) and by its
    ``channel`` or ``name`` attribute.
    """
    import h5py

    found: dict[str, tuple[str, float, float]] = {}
    other: list[str] = []

    def visit(name: str, obj: Any) -> None:
        if not isinstance(obj, h5py.Dataset):
            return
        attrs = obj.attrs
        for _, t0_key, dt_key in HDF5_LAYOUTS:
            if t0_key in attrs and dt_key in attrs and obj.ndim == 1:
                entry = (name, float(attrs[t0_key]), float(attrs[dt_key]))
                for key in ("channel", "name"):
                    label = attrs.get(key)
                    if isinstance(label, bytes):
                        label = label.decode("utf-8", "replace")
                    if isinstance(label, str) and label and label != "None":
                        found.setdefault(label, entry)
                found[name] = entry
                return
        other.append(name)

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return found, other


def list_channels(path: Path, kind: str) -> list[str]:
    """Return the channel names a GWF (``kind="gwf"``) or HDF5 file holds.

    Raises
    ------
    NotAFrameFileError
        For a damaged file, a GWF file of another format version, or an HDF5 file with no
        dataset of a supported layout (:data:`HDF5_LAYOUTS`, named in the message).
    """
    if kind == "gwf":
        _gwpy()
        check_gwf(path)  # raises NotAFrameFileError, a ValueError: outside the try
    try:
        if kind == "gwf":
            from gwpy.io.gwf import get_channel_names

            return [str(c) for c in get_channel_names(str(path), backend="lalframe")]
        found, other = _hdf5_catalogue(path)
    except (OSError, RuntimeError, ValueError) as exc:
        raise NotAFrameFileError(f"{path}: not a readable {kind.upper()} file: {exc}") from None
    if not found:
        shown = ", ".join(other[:6]) + (" ..." if len(other) > 6 else "")
        raise NotAFrameFileError(
            f"{path}: no HDF5 layout this importer reads (datasets: {shown or 'none'}); "
            f"it reads {_HDF5_SUPPORTED}"
        )
    return sorted(found)


def check_channels(path: Path, present: Sequence[str], wanted: Sequence[str]) -> None:
    """Raise :class:`MissingChannelError` naming every wanted channel the file lacks."""
    have = set(present)
    missing = [c for c in wanted if c not in have]
    if not missing:
        return
    hints = []
    for c in missing:
        close = difflib.get_close_matches(c, list(present), n=3, cutoff=0.6)
        hints.append(f"{c} (closest: {', '.join(close)})" if close else c)
    shown = ", ".join(list(present)[:8]) + (" ..." if len(present) > 8 else "")
    raise MissingChannelError(
        f"{path}: no channel {'; '.join(hints)} (the file holds {len(present)} channels: "
        f"{shown or 'none'})"
    )


def read_series(
    path: Path, kind: str, channels: Sequence[str]
) -> list[tuple[str, float, float, np.ndarray[Any, np.dtype[np.float64]]]]:
    """Read channels of a GWF file (``TimeSeriesDict.read``, LALFrame) or an HDF5 file.

    Returns
    -------
    list of (channel, gps_start_s, sample_rate_hz, values)
    """
    if kind == "hdf5":
        return _read_hdf5(path, channels)
    tsd = _gwpy()
    check_channels(path, list_channels(path, kind), channels)
    try:
        data = tsd.read(str(path), list(channels), format=kind, backend="lalframe")
    except (OSError, RuntimeError, ValueError, KeyError) as exc:
        raise NotAFrameFileError(
            f"{path}: damaged {kind.upper()} file: cannot read {', '.join(channels)}: {exc}"
        ) from None
    out = []
    for c in channels:
        ts = data[c]
        out.append(
            (
                c,
                float(ts.t0.to_value("s")),
                float(ts.sample_rate.to_value("Hz")),
                np.asarray(ts.value, dtype=np.float64),
            )
        )
    return out


def _read_hdf5(
    path: Path, channels: Sequence[str]
) -> list[tuple[str, float, float, np.ndarray[Any, np.dtype[np.float64]]]]:
    """Read channels of an HDF5 file of a supported layout with h5py (as gwpy does)."""
    import h5py

    check_channels(path, list_channels(path, "hdf5"), channels)
    found, _ = _hdf5_catalogue(path)
    for c in channels:
        name, t0, dt = found[c]
        if not (np.isfinite(t0) and np.isfinite(dt) and dt > 0):
            raise NotAFrameFileError(
                f"{path}: channel {c} (dataset {name}) starts at GPS {t0} s with sample "
                f"spacing {dt} s; both must be finite, the spacing positive"
            )
    out = []
    try:
        with h5py.File(path, "r") as f:
            for c in channels:
                name, t0, dt = found[c]
                values = np.asarray(f[name][()], dtype=np.float64)
                out.append((c, t0, 1.0 / dt, values))
    except (OSError, RuntimeError, ValueError, TypeError) as exc:
        raise NotAFrameFileError(
            f"{path}: damaged HDF5 file: cannot read {', '.join(channels)}: {exc}"
        ) from None
    return out
