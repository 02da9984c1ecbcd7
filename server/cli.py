"""The ``modescope`` command line.

``simulate``, ``info`` and ``identify`` come from :mod:`recordings`; ``serve`` is the
server's. This module is the only place that knows all of them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import recordings

from .settings import Settings, is_loopback

__all__ = ["build_parser", "main", "serve"]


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
    register = getattr(recordings, "register_commands", None)
    if register is not None:
        register(sub)
    return parser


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
