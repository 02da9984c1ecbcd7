"""The recording store: uploaded and demo recordings under ``data_dir/recordings``.

Uploads (MCAP, or frame files converted into MCAP) are streamed to a temporary file
(bounded by ``max_upload_bytes``), opened with :func:`recordings.open_recording` to
validate them, and only then renamed into place.
"""

from __future__ import annotations

import asyncio
import builtins
import contextlib
import json
import math
import os
import threading
import uuid
from collections.abc import AsyncIterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from recordings import parse_channel_map

from .errors import InvalidInputError, NotFoundError, PayloadTooLargeError, UnsupportedMediaError
from .frame_import import FRAME_SUFFIXES, convert_in_child
from .sources import SignalSource, open_source, save_arrays
from .storage import atomic_write_bytes

__all__ = ["RecordingStore"]

MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Target rate of a frame-file upload without a ``rate`` field, Hz (``modescope import``'s).
DEFAULT_IMPORT_RATE_HZ = 50.0


def _frame_options(
    filename: str, suspension: str | None, rate_hz: float | None, channels_toml: str | None
) -> tuple[str, float, dict[str, str] | None]:
    """Check the form fields of a frame-file upload before anything is received."""
    sus = (suspension or "").strip()
    if not sus:
        raise InvalidInputError(
            f"{filename}: a frame file needs the form field 'suspension' (e.g. WE)"
        )
    rate = DEFAULT_IMPORT_RATE_HZ if rate_hz is None else float(rate_hz)
    if not (math.isfinite(rate) and rate > 0):
        raise InvalidInputError(f"rate is {rate_hz}: it must be a positive rate in Hz")
    text = (channels_toml or "").strip()
    cmap = parse_channel_map(text, where="the form field 'channels'") if text else None
    return sus, rate, cmap


class RecordingStore:
    """Recordings on disk: ``<id>.mcap`` or ``<id>.npz`` plus ``<id>.json`` (summary)."""

    def __init__(self, root: Path, *, max_upload_bytes: int) -> None:
        self.root = root
        self.max_upload_bytes = max_upload_bytes
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()

    def _summarise(
        self, rid: str, path: Path, source: SignalSource, *, demo: bool, name: str
    ) -> dict[str, Any]:
        summary = {
            "id": rid,
            "name": name,
            "suspension": source.suspension,
            "duration_s": float(source.duration_s),
            "sample_rate_hz": float(source.sample_rate_hz),
            "signals": list(source.signals),
            "demo": demo,
            "file": path.name,
            "size_bytes": path.stat().st_size,
            "metadata": {str(k): str(v) for k, v in dict(source.metadata).items()},
        }
        atomic_write_bytes(self.root / f"{rid}.json", json.dumps(summary).encode())
        return summary

    async def add_upload(
        self,
        chunks: AsyncIterator[bytes],
        filename: str,
        *,
        suspension: str | None = None,
        rate_hz: float | None = None,
        channels_toml: str | None = None,
    ) -> dict[str, Any]:
        """Store an uploaded recording streamed as ``chunks``; return its summary.

        An ``.mcap`` file is validated and stored as it is; a frame file (``.gwf``,
        ``.h5``/``.hdf5``, ``.csv``, ``.npz``) is converted into an MCAP recording by
        :func:`recordings.import_archive` in a child process (see
        :mod:`server.services.frame_import`), with the channel map ``channels_toml``
        (TOML text) or the built-in pattern for ``suspension``, at ``rate_hz`` (default
        50 Hz). On any failure nothing in the store changes.
        """
        lower = filename.lower()
        frame = lower.endswith(FRAME_SUFFIXES)
        if not (frame or lower.endswith(".mcap")):
            raise UnsupportedMediaError(
                f"{filename!r} is neither an MCAP recording (.mcap) nor a frame file "
                f"({', '.join(FRAME_SUFFIXES)})"
            )
        options = _frame_options(filename, suspension, rate_hz, channels_toml) if frame else None
        rid = uuid.uuid4().hex[:12]
        suffix = Path(lower).suffix
        tmp = self.root / f".{rid}.upload{suffix}"
        converted = self.root / f".{rid}.import.mcap"
        final = self.root / f"{rid}.mcap"
        try:
            await self._receive(chunks, tmp, filename, check_magic=not frame)
            if options is not None:
                sus, rate, cmap = options
                await asyncio.to_thread(
                    convert_in_child,
                    tmp,
                    converted,
                    filename=filename,
                    suspension=sus,
                    rate_hz=rate,
                    channels=cmap,
                )
                tmp.unlink()
                tmp = converted
            source = open_source(tmp)
            os.replace(tmp, final)
            return self._summarise(rid, final, source, demo=False, name=filename)
        except BaseException:
            for p in (tmp, converted):
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()
            raise

    async def _receive(
        self, chunks: AsyncIterator[bytes], tmp: Path, filename: str, *, check_magic: bool
    ) -> None:
        """Stream ``chunks`` to ``tmp``, bounded by ``max_upload_bytes``."""
        size = 0
        with tmp.open("wb") as fh:
            first = check_magic
            async for chunk in chunks:
                if first and chunk:
                    if not chunk.startswith(MCAP_MAGIC[: len(chunk)]):
                        raise InvalidInputError(
                            f"{filename!r} does not start with the MCAP magic bytes: "
                            "it is not an MCAP file"
                        )
                    first = False
                size += len(chunk)
                if size > self.max_upload_bytes:
                    raise PayloadTooLargeError(
                        f"the upload exceeds this server's limit of {self.max_upload_bytes} "
                        "bytes (MODESCOPE_MAX_UPLOAD_BYTES)"
                    )
                fh.write(chunk)
        if size == 0:
            raise InvalidInputError(f"{filename!r} is empty")

    def add_arrays(
        self,
        *,
        suspension: str,
        sample_rate_hz: float,
        data: Mapping[str, NDArray[np.float64]],
        name: str = "",
        demo: bool = False,
        rid: str | None = None,
    ) -> dict[str, Any]:
        """Store arrays as a recording (tests, the demo); return its summary."""
        rid = rid or uuid.uuid4().hex[:12]
        path = self.root / f"{rid}.npz"
        tmp = self.root / f".{rid}.tmp.npz"
        save_arrays(tmp, suspension=suspension, sample_rate_hz=sample_rate_hz, data=data)
        os.replace(tmp, path)
        return self._summarise(rid, path, open_source(path), demo=demo, name=name or rid)

    def add_file(self, path: Path, *, name: str, demo: bool, rid: str) -> dict[str, Any]:
        """Register a recording file already written into the store (the demo)."""
        return self._summarise(rid, path, open_source(path), demo=demo, name=name)

    def get(self, rid: str) -> dict[str, Any]:
        """Summary of recording ``rid``; NotFoundError when unknown."""
        if not rid.replace("-", "").replace("_", "").isalnum():
            raise NotFoundError(f"no recording with id {rid!r}")
        path = self.root / f"{rid}.json"
        if not path.is_file():
            raise NotFoundError(f"no recording with id {rid!r}")
        summary: dict[str, Any] = json.loads(path.read_bytes())
        return summary

    def path(self, rid: str) -> Path:
        """Return the data file of recording ``rid``."""
        return self.root / str(self.get(rid)["file"])

    def list(self) -> builtins.list[dict[str, Any]]:
        """Every recording's summary, demo ones first."""
        out = []
        for p in self.root.glob("*.json"):
            with contextlib.suppress(OSError, ValueError):
                out.append(json.loads(p.read_bytes()))
        out.sort(key=lambda s: (not s.get("demo", False), s.get("name", "")))
        return out
