"""``import_archive``: detector files in, one recording in the contract's layout out."""

from __future__ import annotations

import itertools
import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ArchiveError
from ..writer import RecordingWriter
from . import _frames
from ._channels import (
    DEFAULT_PATTERN,
    channel_map_from_pattern,
    check_channel_map,
    check_one_suspension,
)
from ._sources import Segment, read_source, source_format
from ._timeline import Run, crop, decimate, gps_text, intersect, join, slice_runs

__all__ = ["ImportResult", "import_archive"]

_BLOCK_S = 60.0  # samples written per call (and per progress step): one minute of data


@dataclass(frozen=True)
class ImportResult:
    """What :func:`import_archive` wrote.

    Attributes
    ----------
    path : Path
        The recording.
    samples : int
        Samples per signal written.
    gps_start, gps_end : str
        GPS time of the first sample and one period after the last, s (exact decimal).
    gaps : tuple of (str, str)
        GPS spans inside ``[gps_start, gps_end)`` left out because a channel had no data.
    channels : dict of str to str
        Signal to detector channel.
    source_rates_hz : dict of str to tuple of float
        Each signal's sample rate(s) in the sources.
    metadata : dict of str to str
        The ``modescope.session`` record written (provenance included).
    """

    path: Path
    samples: int
    gps_start: str
    gps_end: str
    gaps: tuple[tuple[str, str], ...]
    channels: dict[str, str]
    source_rates_hz: dict[str, tuple[float, ...]]
    metadata: dict[str, str] = field(repr=False)


def _gps_arg(value: float | None, name: str) -> int | None:
    if value is None:
        return None
    if not np.isfinite(value) or value < 0:
        raise ArchiveError(f"{name} must be a GPS time in seconds, got {value}")
    return round(float(value) * 1e9)


def import_archive(
    sources: Sequence[str | Path],
    output: str | Path,
    *,
    suspension: str,
    sample_rate_hz: float,
    channels: Mapping[str, str] | None = None,
    pattern: str = DEFAULT_PATTERN,
    gps_start: float | None = None,
    gps_end: float | None = None,
    excitation: str | None = None,
    progress: Callable[[float], None] | None = None,
) -> ImportResult:
    """Import detector files (GWF, HDF5, CSV, NPZ) into one recording of the contract.

    Parameters
    ----------
    sources : sequence of str or Path
        Files in any order that together cover a span; gaps between them stay gaps.
    output : str or Path
        The ``.mcap`` recording to write; replaced only once the import has succeeded.
    suspension : str
        The suspension the channels belong to (``"WE"``); one per import: channels of
        other suspensions in the files are not read, and a map whose channels name the
        suspension only in part is refused (:func:`check_one_suspension`).
    sample_rate_hz : float
        The monitor's rate, Hz; every channel's rate must be an integer multiple of it.
    channels : mapping of str to str, optional
        Signal (``xLvdt``) to detector channel; whole topics. Default: ``pattern``.
    pattern : str
        Channel pattern used without ``channels`` (see
        :func:`~recordings.importers.channel_map_from_pattern`).
    gps_start, gps_end : float, optional
        Import only ``[gps_start, gps_end)``, GPS seconds.
    excitation : str, optional
        The ``excitation`` entry of the session record (e.g. ``xCorr``, ``none``).
    progress : callable, optional
        Called with the fraction done (0..1).

    Returns
    -------
    ImportResult

    Raises
    ------
    NotAFrameFileError, MissingChannelError, ChannelMapError, SampleRateError,
    OverlappingSourcesError, NoDataError, ArchiveError
        Naming the file, the channel or the GPS span; ``output`` is left as it was.
    OSError
        When a file cannot be read or the output cannot be written.
    """
    fs = float(sample_rate_hz)
    if not np.isfinite(fs) or fs <= 0:
        raise ArchiveError(f"the target rate must be positive, got {sample_rate_hz} Hz")
    if not sources:
        raise ArchiveError("no source file given")
    cmap = (
        check_channel_map(channels) if channels else channel_map_from_pattern(suspension, pattern)
    )
    check_one_suspension(cmap, suspension)
    out = Path(output)
    names = [str(s) for s in sources]
    paths = [Path(s) for s in sources]
    for p in paths:
        if p.exists() and out.exists() and p.resolve() == out.resolve():
            raise ArchiveError(f"{out}: the output is also a source")
    start_ns, end_ns = _gps_arg(gps_start, "gps_start"), _gps_arg(gps_end, "gps_end")
    report = progress or (lambda _f: None)

    by_channel, formats = _read_all(paths, names, list(cmap.values()), report)
    joined = {c: join(segs) for c, segs in by_channel.items()}
    starts = [s.start_ns for segs in joined.values() for s in segs]
    if not starts:
        raise ArchiveError(f"{', '.join(names)}: the mapped channels hold no finite sample")
    anchor = (min(starts) // 1_000_000_000) * 1_000_000_000
    runs: dict[str, list[Run]] = {}
    for c, segs in joined.items():
        runs[c] = [r for s in segs if (r := decimate(s, fs, anchor)) is not None]
    coverage = "; ".join(
        f"{sig} ({c}) covers "
        + (
            ", ".join(f"{gps_text(s.start_ns)}-{gps_text(s.end_ns)}" for s in joined[c])
            or "nothing"
        )
        for sig, c in cmap.items()
    )
    spans = crop(intersect(runs), anchor, fs, start_ns, end_ns, coverage)
    report(0.75)

    def grid_ns(n: int) -> int:
        return anchor + round(n * 1e9 / fs)

    rates = {
        sig: tuple(sorted({s.sample_rate_hz for s in by_channel[c]})) for sig, c in cmap.items()
    }
    gaps = tuple(
        (gps_text(grid_ns(a[1])), gps_text(grid_ns(b[0]))) for a, b in itertools.pairwise(spans)
    )
    first, last = gps_text(grid_ns(spans[0][0])), gps_text(grid_ns(spans[-1][1]))
    metadata = _provenance(names, formats, cmap, rates, first, last, gaps, excitation)
    samples = _write(out, suspension, fs, metadata, cmap, runs, spans, grid_ns, report)
    return ImportResult(out, samples, first, last, gaps, dict(cmap), rates, metadata)


def _read_all(
    paths: Sequence[Path],
    names: Sequence[str],
    channels: list[str],
    report: Callable[[float], None],
) -> tuple[dict[str, list[Segment]], list[str]]:
    """Read every source: each channel's segments, and each file's format."""
    by_channel: dict[str, list[Segment]] = {c: [] for c in channels}
    formats: list[str] = []
    for k, (p, name) in enumerate(zip(paths, names, strict=True)):
        formats.append(source_format(p))
        for seg in read_source(p, name, channels):
            by_channel[seg.channel].append(seg)
        report(0.7 * (k + 1) / len(paths))
    return by_channel, formats


def _provenance(
    names: Sequence[str],
    formats: Sequence[str],
    cmap: Mapping[str, str],
    rates: Mapping[str, tuple[float, ...]],
    first: str,
    last: str,
    gaps: Sequence[tuple[str, str]],
    excitation: str | None,
) -> dict[str, str]:
    """Return the ``modescope.session`` entries of an import (JSON for lists and maps)."""
    metadata = {
        "description": f"imported from {len(names)} file(s), GPS {first} to {last}",
        "source_files": json.dumps(list(names)),
        "source_formats": ",".join(dict.fromkeys(formats)),
        "source_channels": json.dumps(dict(cmap)),
        "source_sample_rates_hz": json.dumps({k: list(v) for k, v in rates.items()}),
        "source_gps_start": first,
        "source_gps_end": last,
        "source_gaps_gps": json.dumps([list(g) for g in gaps]),
        "resampling": "scipy.signal.resample_poly (Kaiser-window FIR, down by rate/target), "
        "the 10 samples nearest each gap, where the filter reaches past the data, left out",
        "time_scale": "UTC from GPS with leap seconds (gwpy from_gps)",
    }
    if excitation is not None:
        metadata["excitation"] = excitation
    if "gwf" in formats or "hdf5" in formats:
        metadata["importer"] = f"modescope import ({_frames.backend_versions()})"
    return metadata


def _write(
    out: Path,
    suspension: str,
    fs: float,
    metadata: Mapping[str, str],
    cmap: Mapping[str, str],
    runs: Mapping[str, Sequence[Run]],
    spans: Sequence[tuple[int, int]],
    grid_ns: Callable[[int], int],
    report: Callable[[float], None],
) -> int:
    """Write the spans to a temporary file beside ``out`` and rename it over ``out``."""
    tmp = out.with_name(f".{out.name}.{os.getpid()}.partial")
    total = sum(b - a for a, b in spans)
    step = max(1, round(_BLOCK_S * fs))
    done = 0
    try:
        with RecordingWriter(tmp, suspension=suspension, sample_rate_hz=fs, metadata=metadata) as w:
            for a, b in spans:
                offset = _frames.gps_utc_offset_ns(grid_ns(a))
                if _frames.gps_utc_offset_ns(grid_ns(b - 1)) != offset:
                    raise ArchiveError(
                        f"GPS {gps_text(grid_ns(a))} to {gps_text(grid_ns(b))} spans a leap "
                        "second, which UTC timestamps cannot hold evenly; import each side "
                        "with --gps-start/--gps-end"
                    )
                for lo in range(a, b, step):
                    hi = min(b, lo + step)
                    block = {sig: slice_runs(runs[c], (lo, hi)) for sig, c in cmap.items()}
                    w.write_block(grid_ns(lo) + offset, block)
                    done += hi - lo
                    report(0.75 + 0.25 * done / total)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return done
