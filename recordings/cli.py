"""The ``simulate`` and ``info`` subcommands of ``modescope``.

Registered into the ``modescope`` parser by :func:`register_commands`; every handler
returns an exit status and reports errors as one line naming the file and the problem,
never a traceback. ``identify`` is the server's (:mod:`server.cli`): the one
identification service the server's jobs use too.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

from .errors import RecordingError
from .reader import Recording, open_recording
from .sim import (
    INPUT_NAMES,
    SCENARIOS,
    scenario_named,
    simulate_ambient,
    simulate_experiment,
    superattenuator_plant,
    write_demo,
    write_simulation,
)

__all__ = ["ProgressBar", "mapping_option", "parse_mapping", "register_commands"]

Handler = Callable[[argparse.Namespace], int]


class ProgressBar:
    """A one-line progress bar on a stream, shown once a task has run for ``delay_s``.

    Call it with the fraction done (0..1); :meth:`close` ends the line.
    """

    def __init__(self, label: str, *, stream: IO[str] | None = None, delay_s: float = 1.0) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.delay_s = delay_s
        self._t0 = time.monotonic()
        self._last = -1.0
        self._shown = False

    def __call__(self, fraction: float) -> None:
        """Show ``fraction`` (0..1) done."""
        now = time.monotonic()
        if now - self._t0 < self.delay_s or now - self._last < 0.1:
            return
        self._last = now
        f = min(1.0, max(0.0, float(fraction)))
        width = 30
        full = round(f * width)
        self.stream.write(f"\r{self.label} [{'#' * full}{'.' * (width - full)}] {f * 100:5.1f}%")
        self.stream.flush()
        self._shown = True

    def close(self) -> None:
        """End the bar's line (if it was shown)."""
        if self._shown:
            self.stream.write(f"\r{self.label} [{'#' * 30}] 100.0%\n")
            self.stream.flush()
            self._shown = False


def _fail(command: str, message: str, status: int = 1) -> int:
    print(f"modescope {command}: error: {message}", file=sys.stderr)
    return status


def _guarded(command: str, fn: Handler) -> Handler:
    """Run a handler; turn every error into one line on stderr and an exit status."""

    def run(args: argparse.Namespace) -> int:
        try:
            return fn(args)
        except RecordingError as exc:
            return _fail(command, str(exc))
        except OSError as exc:
            name = exc.filename if exc.filename is not None else ""
            return _fail(command, f"{name}: {exc.strerror or exc}" if name else str(exc))
        except KeyboardInterrupt:
            return _fail(command, "interrupted", 130)
        except Exception as exc:  # never a traceback for a user
            return _fail(command, f"{type(exc).__name__}: {exc}", 70)

    return run


def register_commands(subparsers: Any) -> None:
    """Add ``simulate`` and ``info`` to the ``modescope`` subparsers."""
    p = subparsers.add_parser(
        "simulate",
        help="write simulated recordings (the demo set, an experiment or an ambient session)",
        description=(
            "Write recordings of the simulated Virgo superattenuator with their truth "
            "(NAME.truth.json beside each). Without --kind: the demo set (three 1800 s "
            "excitations and a 2 h ambient session with an IP temperature drift)."
        ),
    )
    p.add_argument("out", help="output directory (demo) or .mcap file (--kind)")
    p.add_argument("--kind", choices=["demo", "experiment", "ambient"], default="demo")
    p.add_argument("--drive", choices=list(INPUT_NAMES), default="xCorr")
    p.add_argument("--scenario", choices=list(SCENARIOS), default="stationary")
    p.add_argument("--duration-s", type=float, default=None, help="length (s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--loops",
        choices=["open", "closed"],
        default="open",
        help="ambient: the IP damping loops open, or closed (coil signals = corrections)",
    )
    p.add_argument(
        "--variation",
        type=float,
        default=0.0,
        help="0: the nominal plant; 1: the seed's member of the plant family (experiment, ambient)",
    )
    p.add_argument("--suspension", default="WE")
    p.set_defaults(handler=_guarded("simulate", _simulate))

    p = subparsers.add_parser(
        "info",
        help="print a recording's summary and any damage found",
        description="Print each recording's summary; check every record; exit 1 on damage.",
    )
    p.add_argument("recordings", nargs="+", metavar="REC.mcap")
    mapping_option(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(handler=_guarded("info", _info))

    from .import_cli import register_import  # here: import_cli imports this module

    register_import(subparsers)


def mapping_option(p: argparse.ArgumentParser) -> None:
    """Add the repeatable ``--map SIGNAL=TOPIC.FIELD`` option (foreign recordings).

    :func:`parse_mapping` reads it back; ``server.cli`` uses both for ``identify``.
    """
    p.add_argument(
        "--map",
        action="append",
        default=[],
        metavar="SIGNAL=TOPIC.FIELD",
        help="read a foreign recording: e.g. --map xLvdt=/ip/pose.position.x (repeatable)",
    )


def parse_mapping(args: argparse.Namespace) -> dict[str, str] | None:
    """Return the ``--map`` options as ``{signal: topic.field}`` (None when none is given)."""
    out: dict[str, str] = {}
    for item in args.map:
        name, sep, target = item.partition("=")
        if not sep or not name.strip() or not target.strip():
            raise RecordingError(f"--map {item!r}: expected SIGNAL=TOPIC.FIELD")
        out[name.strip()] = target.strip()
    return out or None


# --------------------------------------------------------------------------- simulate
def _simulate(args: argparse.Namespace) -> int:
    out = Path(args.out)
    bar = ProgressBar("simulate")
    t0 = time.monotonic()
    if args.kind == "demo":
        if args.loops != "open" or args.variation != 0:
            return _fail("simulate", "the demo set is the nominal plant, loops open")
        kw: dict[str, Any] = {}
        if args.duration_s is not None:
            kw = {"experiment_s": args.duration_s, "ambient_s": 4 * args.duration_s}
        demo = write_demo(out, seed=args.seed, suspension=args.suspension, progress=bar, **kw)
        paths = [*demo.all_recordings(), *demo.truth.values(), demo.plant_truth]
    else:
        if out.suffix != ".mcap":
            return _fail("simulate", f"{out}: with --kind {args.kind}, give a .mcap file name")
        plant = superattenuator_plant(args.seed, variation=args.variation)
        if args.kind == "experiment":
            if args.loops != "open":
                return _fail("simulate", "the excitation experiments run with the loops open")
            sim = simulate_experiment(
                plant, args.drive, args.duration_s or 1800.0, seed=args.seed + 1
            )
            text = f"open-loop excitation of {args.drive}"
        else:
            sim = simulate_ambient(
                plant,
                args.duration_s or 7200.0,
                scenario=scenario_named(args.scenario),
                seed=args.seed + 1,
                loops=args.loops,
            )
            text = f"ambient session, scenario {args.scenario}, loops {args.loops}"
        out.parent.mkdir(parents=True, exist_ok=True)
        paths = list(write_simulation(sim, out, suspension=args.suspension, description=text))
    bar.close()
    for p in paths:
        print(p)
    print(f"wrote {len(paths)} files in {time.monotonic() - t0:.1f} s", file=sys.stderr)
    return 0


# --------------------------------------------------------------------------- info
def _iso(t_ns: int) -> str:
    return datetime.fromtimestamp(t_ns / 1e9, tz=UTC).isoformat(timespec="milliseconds")


def _summary(rec: Recording) -> dict[str, Any]:
    return {
        "path": str(rec.path),
        "suspensions": list(rec.suspensions),
        "signals": list(rec.signals),
        "topics": list(rec.topics),
        "sample_rate_hz": rec.sample_rate_hz,
        "start": _iso(rec.start_ns) if rec.start_ns else None,
        "start_ns": rec.start_ns,
        "duration_s": rec.duration_s,
        "messages": rec.message_count,
        "metadata": dict(rec.metadata),
        "attachments": [
            {"name": a.name, "media_type": a.media_type, "size": a.size} for a in rec.attachments
        ],
        "complete": rec.complete,
    }


def _info(args: argparse.Namespace) -> int:
    status = 0
    reports = []
    for name in args.recordings:
        path = Path(name)
        mapping = parse_mapping(args)
        try:
            rec = open_recording(path, mapping=mapping)
            damage = rec.check()
        except RecordingError as exc:
            damage = exc
            rec = open_recording(path, mapping=mapping, salvage=True)
        summary = _summary(rec)
        if damage is not None:
            status = 1
            summary["damage"] = str(damage)
            summary["damage_kind"] = type(damage).__name__
            summary["salvageable_messages"] = rec.message_count
        timing = rec.timing_report() if rec.signals else None
        summary["timing"] = "timing: regular" if timing is None or timing.ok else str(timing)
        summary["alarms"] = len(rec.alarms()) if damage is None else None
        reports.append(summary)
        if not args.json:
            _print_info(summary)
    if args.json:
        print(json.dumps(reports if len(reports) > 1 else reports[0], indent=1))
    return status


def _print_info(s: dict[str, Any]) -> None:
    print(f"{s['path']}")
    print(f"  suspensions   {', '.join(s['suspensions']) or '-'}")
    print(f"  signals       {', '.join(s['signals']) or '-'}")
    print(f"  topics        {', '.join(s['topics']) or '-'}")
    fs = s["sample_rate_hz"]
    print(f"  sample rate   {fs:g} Hz" if math.isfinite(fs) else "  sample rate   unknown")
    print(f"  start         {s['start'] or '-'}")
    print(f"  duration      {s['duration_s']:.3f} s ({s['messages']} messages)")
    for k, v in s["metadata"].items():
        if k not in ("suspension", "sample_rate_hz"):
            print(f"  {k:<13} {v}")
    for a in s["attachments"]:
        print(f"  attachment    {a['name']} ({a['media_type']}, {a['size']} bytes)")
    if s["alarms"]:
        print(f"  alarms        {s['alarms']} transitions logged")
    print(f"  {s['timing']}")
    if "damage" in s:
        print(f"  DAMAGED       {s['damage_kind']}: {s['damage']}")
        print(f"  salvage       {s['salvageable_messages']} complete messages before the damage")
    else:
        print("  check         every record sound")
