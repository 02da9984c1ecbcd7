"""GWF frame files and HDF5 files through gwpy (LALFrame backend), and GPS to UTC.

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
from typing import Any

import numpy as np

from ..errors import ArchiveError, MissingChannelError, NotAFrameFileError

__all__ = [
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
            f"{path}: frame format version {version}; this importer reads version {_GWF_VERSION}"
        )
    n_bytes = int.from_bytes(tail[4:12], "little" if order == "<" else "big")
    if len(tail) < 32 or n_bytes != size:
        raise NotAFrameFileError(
            f"{path}: truncated or damaged GWF file: {size} bytes, and no end-of-file "
            "record giving that length at its end"
        )


def list_channels(path: Path, kind: str) -> list[str]:
    """Return the channel names a GWF (``kind="gwf"``) or HDF5 file holds."""
    _gwpy()
    if kind == "gwf":
        check_gwf(path)
    try:
        if kind == "gwf":
            from gwpy.io.gwf import get_channel_names

            return [str(c) for c in get_channel_names(str(path), backend="lalframe")]
        import h5py

        with h5py.File(path, "r") as f:
            return sorted(k for k, v in f.items() if isinstance(v, h5py.Dataset))
    except (OSError, RuntimeError, ValueError) as exc:
        raise NotAFrameFileError(f"{path}: not a readable {kind.upper()} file: {exc}") from None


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
    """Read channels of a GWF or HDF5 file with ``TimeSeriesDict.read``.

    Returns
    -------
    list of (channel, gps_start_s, sample_rate_hz, values)
    """
    tsd = _gwpy()
    check_channels(path, list_channels(path, kind), channels)
    backend = {"backend": "lalframe"} if kind == "gwf" else {}
    try:
        data = tsd.read(str(path), list(channels), format=kind, **backend)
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
