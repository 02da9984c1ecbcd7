"""Atomic file writes: a crash or a failed upload never leaves half a file behind."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["atomic_write_bytes", "stored_summaries"]


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory.

    ``os.replace`` is atomic on POSIX, so readers see the old file or the new one,
    never a partial one; the temporary file is removed on any failure.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def stored_summaries(root: Path) -> list[dict[str, Any]]:
    """Return the ``summary`` of every ``*.json`` entry under ``root``, oldest first.

    An entry that cannot be read (removed meanwhile, damaged) is passed over, so one bad
    file never hides the others.
    """
    out = []
    for path in sorted(root.glob("*.json"), key=lambda p: p.stat().st_mtime):
        try:
            out.append(json.loads(path.read_bytes())["summary"])
        except (OSError, ValueError, KeyError):
            continue
    return out
