"""The ``modescope`` command line.

``simulate``, ``info`` and ``identify`` come from :mod:`recordings`; ``serve`` is the
server's. This module is the only place that knows all of them.
"""

from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    """Return the ``modescope`` argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="modescope",
        description="Mode monitoring for seismic isolation suspensions.",
    )
    parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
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
