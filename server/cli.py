"""The ``modescope`` command line.

``simulate`` and ``info`` come from :mod:`recordings`; ``serve`` and ``identify`` are the
server's (``identify`` runs the identification service the server's jobs run,
:func:`server.services.identification.identify_recordings`). This module is the only place that
knows all of them.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import recordings

from .settings import Settings, is_loopback

__all__ = ["build_parser", "identify", "main", "serve"]


def serve(args: argparse.Namespace) -> int:
    """Run the server with uvicorn; refuse a non-loopback host without a token."""
    overrides: dict[str, object] = {}
    if args.host is not None:
        overrides["host"] = args.host
    if args.port is not None:
        overrides["port"] = args.port
    if args.data_dir is not None:
        overrides["data_dir"] = Path(args.data_dir)
    if args.no_demo:
        overrides["demo"] = False
    settings = Settings(**overrides)  # type: ignore[arg-type]
    if not is_loopback(settings.host) and not settings.token:
        print(
            f"modescope: refusing to listen on {settings.host} without a token; "
            "set MODESCOPE_TOKEN or use --host 127.0.0.1",
            file=sys.stderr,
        )
        return 2
    import uvicorn

    from .app import create_app

    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="info")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Return the ``modescope`` argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="modescope",
        description="Mode monitoring for seismic isolation suspensions.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("serve", help="run the HTTP server with the embedded demo")
    p.add_argument("--host", default=None, help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="port (default 8000)")
    p.add_argument("--data-dir", default=None, help="where models, recordings, alarms live")
    p.add_argument("--no-demo", action="store_true", help="do not generate the demo")
    p.set_defaults(handler=serve)
    recordings.register_commands(sub)
    p = sub.add_parser(
        "identify",
        help="identify a state-space model (N4SID) from recordings",
        description=(
            "Identify one model from one or more recordings (identified together, as "
            "segments) and write the model document (CONTRACT section 2). The same "
            "service as POST /api/identifications: the same recordings give the same model."
        ),
    )
    p.add_argument("recordings", nargs="+", metavar="REC.mcap")
    recordings.mapping_option(p)
    p.add_argument("--inputs", required=True, help="comma-separated, e.g. xCorr")
    p.add_argument("--outputs", required=True, help="comma-separated, e.g. xLvdt,zLvdt,tyLvdt")
    p.add_argument("--order", type=int, default=None, help="model order (default: chosen)")
    p.add_argument("--weighting", choices=["N4SID", "MOESP", "CVA"], default="N4SID")
    p.add_argument("--horizon", type=int, default=None)
    p.add_argument("--name", default=None, help="model name")
    p.add_argument("-o", "--output", required=True, help="model document to write (.json)")
    p.set_defaults(handler=identify)
    return parser


def _names(text: str) -> list[str]:
    return [n.strip() for n in text.split(",") if n.strip()]


def identify(args: argparse.Namespace) -> int:
    """Run ``modescope identify``: errors are one line on stderr, never a traceback."""
    from .services.identification import USER_ERRORS, identify_recordings, user_error

    bar = recordings.ProgressBar("identify")
    try:
        found = identify_recordings(
            args.recordings,
            _names(args.inputs),
            _names(args.outputs),
            mapping=recordings.parse_mapping(args),
            order=args.order,
            horizon=args.horizon,
            weighting=args.weighting,
            name=args.name,
            progress=bar,
        )
        out = Path(args.output)
        out.write_text(json.dumps(found.document, indent=1) + "\n")
    except KeyboardInterrupt:
        print("modescope identify: error: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename is not None else ""
        print(f"modescope identify: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # never a traceback for a user
        print(f"modescope identify: error: {user_error(exc)}", file=sys.stderr)
        return 1 if isinstance(exc, USER_ERRORS) else 70
    finally:
        bar.close()
    for note in found.notes:
        print(f"modescope identify: note: {note}", file=sys.stderr)
    print(f"order {found.order}: {found.order_reason}")
    print(f"{'mode':>4} {'frequency_hz':>13} {'damping_ratio':>14}")
    for m in found.modes:
        print(f"{m['index']:>4} {m['frequency_hz']:>13.5f} {m['damping_ratio']:>14.5f}")
    print(f"wrote {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the ``modescope`` command; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    return int(handler(args))


if __name__ == "__main__":
    sys.exit(main())
