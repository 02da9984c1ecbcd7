"""The ``import`` subcommand of ``modescope``: detector archive files into a recording.

Registered by :func:`recordings.cli.register_commands`.
"""

from __future__ import annotations

import argparse
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from .cli import ProgressBar, _guarded
from .errors import ArchiveError
from .importers import (
    DEFAULT_PATTERN,
    FORMATS,
    gps_utc_offset_ns,
    import_archive,
    read_channel_map,
)

__all__ = ["register_import"]


class _Bar(ProgressBar):
    """The progress bar, which on failure ends its line without claiming 100 %."""

    def abort(self) -> None:
        """End the bar's line where it stands (if it was shown)."""
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = False


def register_import(subparsers: Any) -> None:
    """Add ``import`` to the ``modescope`` subparsers."""
    p = subparsers.add_parser(
        "import",
        help="import detector files (GWF frames, HDF5, CSV, NPZ) into a recording",
        description=(
            "Read the mapped channels from files that together cover a span (in any order; "
            "gaps stay gaps), decimate them to the monitor's rate with an anti-aliasing "
            "filter, convert GPS to UTC and write one recording in the contract's layout, "
            "with the sources in its metadata."
        ),
    )
    p.add_argument(
        "sources",
        nargs="+",
        metavar="SOURCE",
        help=f"files ({', '.join(FORMATS)}) or directories of them",
    )
    p.add_argument(
        "--channels",
        metavar="MAP.toml",
        help='channel map, one line per signal: xLvdt = "V1:Sa_WE_F0_LVDT_X_500Hz"',
    )
    p.add_argument(
        "--pattern",
        default=DEFAULT_PATTERN,
        help="channel pattern used without --channels, with {suspension}, {kind} "
        "(COIL, LVDT, ACC) and {dof} (X, Z, TY); default %(default)s",
    )
    p.add_argument("--suspension", required=True, help="the suspension, e.g. WE")
    p.add_argument("--rate", type=float, default=50.0, help="target rate, Hz (default 50)")
    p.add_argument("--gps-start", type=float, default=None, help="import from this GPS time")
    p.add_argument("--gps-end", type=float, default=None, help="import up to this GPS time")
    p.add_argument("--excitation", default=None, help="the excited input, e.g. xCorr, or none")
    p.add_argument("-o", "--output", required=True, help="recording to write (.mcap)")
    p.set_defaults(handler=_guarded("import", _import))


def _expand(sources: list[str]) -> list[str]:
    out: list[str] = []
    for s in sources:
        p = Path(s)
        if p.is_dir():
            found = sorted(str(f) for f in p.iterdir() if f.suffix.lower() in FORMATS)
            if not found:
                raise ArchiveError(f"{s}: a directory with no {', '.join(FORMATS)} file")
            out.extend(found)
        else:
            out.append(s)
    return out


def _utc(gps_text: str) -> str:
    sec, _, frac = gps_text.partition(".")
    gps_ns = int(sec) * 1_000_000_000 + (int(frac.ljust(9, "0")) if frac else 0)
    unix_ns = gps_ns + gps_utc_offset_ns(gps_ns)
    t = datetime.fromtimestamp(unix_ns // 1_000_000_000, tz=UTC)
    return t.isoformat().replace("+00:00", "Z")


def _import(args: argparse.Namespace) -> int:
    channels = read_channel_map(args.channels) if args.channels else None
    sources = _expand(args.sources)
    bar = _Bar("import")
    try:
        result = import_archive(
            sources,
            args.output,
            suspension=args.suspension,
            sample_rate_hz=args.rate,
            channels=channels,
            pattern=args.pattern,
            gps_start=args.gps_start,
            gps_end=args.gps_end,
            excitation=args.excitation,
            progress=bar,
        )
    except BaseException:
        bar.abort()
        raise
    bar.close()
    rates = ", ".join(
        f"{sig} {'/'.join(f'{r:g}' for r in rs)} Hz" for sig, rs in result.source_rates_hz.items()
    )
    print(f"wrote {result.path}: {result.samples} samples per signal at {args.rate:g} Hz")
    print(
        f"  GPS {result.gps_start} to {result.gps_end} "
        f"(UTC {_utc(result.gps_start)} to {_utc(result.gps_end)})"
    )
    print(f"  from {len(sources)} file(s); source rates: {rates}")
    for a, b in result.gaps:
        print(f"  gap   GPS {a} to {b} (not every channel has data there; kept as a gap)")
    return 0
