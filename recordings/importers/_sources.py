"""Source files of an import: what format each is, and its channels as segments.

A :class:`Segment` is one channel's uninterrupted run of samples from one file; a run of
non-finite samples (how some archives mark missing data) ends a segment, so gaps stay
gaps from the first step on.
"""

from __future__ import annotations

import csv
import itertools
import math
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from ..errors import ArchiveError, NotAFrameFileError
from . import _frames

__all__ = ["FORMATS", "Segment", "gps_ns", "read_source", "source_format"]

FloatArray = np.ndarray[Any, np.dtype[np.float64]]

FORMATS: Final = {".gwf": "gwf", ".h5": "hdf5", ".hdf5": "hdf5", ".csv": "csv", ".npz": "npz"}
_MAGIC: Final = {b"IGWD": "gwf", b"\x89HDF": "hdf5", b"PK\x03\x04": "npz"}
CSV_TIME: Final = "gps_time"


@dataclass(frozen=True)
class Segment:
    """One channel's contiguous samples from one source.

    Attributes
    ----------
    channel : str
    source : str
        The file, as given.
    start_ns : int
        GPS time of the first sample, ns.
    sample_rate_hz : float
    values : (n_samples,) float array
        Every sample finite.
    """

    channel: str
    source: str
    start_ns: int
    sample_rate_hz: float
    values: FloatArray

    @property
    def end_ns(self) -> int:
        """GPS time one sample period after the last sample, ns."""
        return self.start_ns + round(self.values.size * 1e9 / self.sample_rate_hz)


def gps_ns(gps_s: float, sample_rate_hz: float) -> int:
    """Return a GPS time in ns, snapped to the sample grid of its second when close to it.

    Archives keep times as float seconds (about 0.2 µs resolution near GPS 1.4e9); frame
    data start on a sample of an integer GPS second, and this recovers it exactly.
    """
    sec = math.floor(gps_s)
    sub = (gps_s - sec) * sample_rate_hz
    k = round(sub)
    if abs(sub - k) < 1e-3:
        return sec * 1_000_000_000 + round(k * 1e9 / sample_rate_hz)
    return sec * 1_000_000_000 + round((gps_s - sec) * 1e9)


def _rate(rate: float, where: str) -> float:
    if not math.isfinite(rate) or rate <= 0:
        raise ArchiveError(f"{where}: sample rate {rate} Hz is not positive")
    # Archive rates are whole numbers of Hz; 1/dt from float times misses them by ~1e-8.
    r = round(rate)
    return float(r) if r and abs(rate - r) < 1e-6 * rate else float(rate)


def source_format(path: Path) -> str:
    """Return ``gwf``, ``hdf5``, ``csv`` or ``npz`` from the file's first bytes and name.

    Raises
    ------
    NotAFrameFileError
        When neither the content nor the suffix is one of the four, or they disagree.
    OSError
        When the file cannot be read.
    """
    with path.open("rb") as f:
        head = f.read(8)
    sniffed = _MAGIC.get(head[:4])
    named = FORMATS.get(path.suffix.lower())
    if sniffed is not None and named in (None, sniffed):
        return sniffed
    if named == "csv" and sniffed is None:
        return "csv"
    what = f"a {named.upper()} file" if named else "a frame (.gwf), .h5/.hdf5, .csv or .npz file"
    raise NotAFrameFileError(
        f"{path}: not {what}"
        + (f" (its content starts like a {sniffed.upper()} file)" if sniffed else "")
        + (f" (first bytes {head[:4]!r})" if named and not sniffed else "")
    )


def read_source(path: Path, source: str, channels: Sequence[str]) -> list[Segment]:
    """Read every wanted channel of one source into segments.

    Parameters
    ----------
    path : Path
        The file.
    source : str
        Its name for messages and provenance (as the user gave it).
    channels : sequence of str
        Detector channel names; each must be in the file.

    Raises
    ------
    NotAFrameFileError, MissingChannelError, ArchiveError
        Naming the file and the channel.
    """
    kind = source_format(path)
    if kind in ("gwf", "hdf5"):
        series = _frames.read_series(path, kind, channels)
    elif kind == "csv":
        series = _read_csv(path, channels)
    else:
        series = _read_npz(path, channels)
    out: list[Segment] = []
    for channel, t0_s, rate, values in series:
        fs = _rate(rate, f"{source}: channel {channel}")
        start = gps_ns(t0_s, fs)
        out.extend(_split_finite(channel, source, start, fs, values))
    return out


def _split_finite(
    channel: str, source: str, start_ns: int, rate: float, values: FloatArray
) -> list[Segment]:
    good = np.isfinite(values)
    if good.all():
        return [Segment(channel, source, start_ns, rate, values)] if values.size else []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], good.astype(np.int8), [0]])))
    return [
        Segment(channel, source, start_ns + round(a * 1e9 / rate), rate, values[a:b].copy())
        for a, b in zip(edges[::2], edges[1::2], strict=True)
    ]


def _read_csv(path: Path, channels: Sequence[str]) -> list[tuple[str, float, float, FloatArray]]:
    """Read a CSV: a header row naming ``gps_time`` and channels; empty cells are missing."""
    try:
        with path.open(newline="", encoding="utf-8") as f:
            header = [h.strip() for h in next(csv.reader(f), [])]
    except (UnicodeDecodeError, csv.Error) as exc:
        raise NotAFrameFileError(f"{path}: not a CSV file of time series: {exc}") from None
    if CSV_TIME not in header:
        raise NotAFrameFileError(
            f"{path}: a CSV source needs a header row with a {CSV_TIME!r} column "
            f"(GPS seconds) and one column per channel; found {header[:6]}"
        )
    _frames.check_channels(path, [h for h in header if h != CSV_TIME], channels)
    cols = [header.index(CSV_TIME), *(header.index(c) for c in channels)]
    try:
        table = np.genfromtxt(
            path, delimiter=",", skip_header=1, usecols=cols, dtype=np.float64, ndmin=2
        )
    except ValueError as exc:
        raise NotAFrameFileError(f"{path}: rows that are not numbers: {exc}") from None
    t = table[:, 0]
    if t.size < 2 or not np.isfinite(t).all():
        raise ArchiveError(f"{path}: {CSV_TIME} needs two or more finite times")
    steps = np.diff(t)
    dt = float(np.median(steps))
    bad = np.flatnonzero((steps < 0.99 * dt) | ((steps > 1.01 * dt) & (steps < 1.5 * dt)))
    if dt <= 0 or bad.size:
        i = int(bad[0]) if bad.size else 0
        raise ArchiveError(
            f"{path}: {CSV_TIME} is not evenly sampled at row {i + 2}: "
            f"step {steps[i]:.9g} s, the usual step {dt:.9g} s"
        )
    # The period over the whole file, not one step: GPS times as text near 1.4e9 s carry
    # ~0.2 us of rounding, 1e-5 of a 20 ms step but 4e-8 of a few seconds.
    rate = float(np.round(steps / dt).sum()) / float(t[-1] - t[0])
    # A step of 1.5 periods or more is a gap: each run of rows becomes its own series.
    cuts = [0, *(np.flatnonzero(steps >= 1.5 * dt) + 1).tolist(), t.size]
    out: list[tuple[str, float, float, FloatArray]] = []
    for a, b in itertools.pairwise(cuts):
        out.extend((c, float(t[a]), rate, table[a:b, 1 + j]) for j, c in enumerate(channels))
    return out


def _read_npz(path: Path, channels: Sequence[str]) -> list[tuple[str, float, float, FloatArray]]:
    """Read an NPZ: an array per channel, ``gps_start`` and ``sample_rate_hz`` (README)."""
    try:
        with path.open("rb") as f, np.load(f, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise NotAFrameFileError(f"{path}: not a readable .npz file: {exc}") from None
    for key in ("gps_start", "sample_rate_hz"):
        if key not in arrays:
            raise NotAFrameFileError(
                f"{path}: an .npz source needs {key!r} beside one array per channel"
            )
    names = (
        [str(c) for c in arrays["channels"].ravel()]
        if "channels" in arrays
        else sorted(k for k in arrays if k not in ("gps_start", "sample_rate_hz"))
    )
    _frames.check_channels(path, names, channels)
    out = []
    for c in channels:
        i = names.index(c)
        try:
            t0 = float(np.ravel(arrays["gps_start"])[i if arrays["gps_start"].size > 1 else 0])
            fs = float(
                np.ravel(arrays["sample_rate_hz"])[i if arrays["sample_rate_hz"].size > 1 else 0]
            )
            values = np.asarray(arrays[c], dtype=np.float64)
        except (IndexError, KeyError, TypeError, ValueError) as exc:
            raise ArchiveError(f"{path}: channel {c}: {exc!r}") from None
        if values.ndim != 1:
            raise ArchiveError(f"{path}: channel {c} has shape {values.shape}, expected (n,)")
        out.append((c, t0, fs, values))
    return out
