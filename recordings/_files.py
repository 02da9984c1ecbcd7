"""A recording's bytes: read whole, or memory-mapped."""

from __future__ import annotations

import mmap
import os
from pathlib import Path

from ._mcap import Buffer

_MAP_BYTES = 128 << 20


def map_file(path: Path) -> Buffer:
    """Return the file's bytes: read whole when small, memory-mapped when large.

    A map means opening touches only the summary's pages; it is kept for large files
    only because a file truncated in place under a live map faults the process (the
    writer unlinks before rewriting a path, so its own rewrites are safe).
    """
    with path.open("rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size < _MAP_BYTES:
            return f.read()
        return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)


def map_growing(path: Path) -> Buffer:
    """Map a file that is being appended to (growth is safe under a map)."""
    with path.open("rb") as f:
        if os.fstat(f.fileno()).st_size == 0:
            return b""
        return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
