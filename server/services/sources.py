"""Signal sources a session reads from: MCAP recordings, or arrays in an ``.npz``.

Both answer ``read(signals, start_s, stop_s) -> (t_s, data (n_signals, n_samples))`` with
times relative to the start of the recording. The ``.npz`` form (one array per signal plus
``_meta`` JSON) is the server's own, used by tests and by the demo before the recordings
package can write MCAP.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

import recordings
from observer import FloatArray

from .errors import InvalidInputError

__all__ = ["ArraySource", "McapSource", "SignalSource", "open_source", "save_arrays"]


class SignalSource(Protocol):
    """What a session needs from a recording."""

    @property
    def suspension(self) -> str:
        """The suspension the recording belongs to."""
        ...

    @property
    def sample_rate_hz(self) -> float:
        """Samples per second."""
        ...

    @property
    def duration_s(self) -> float:
        """Length in seconds."""
        ...

    @property
    def signals(self) -> tuple[str, ...]:
        """Signal names."""
        ...

    @property
    def metadata(self) -> dict[str, Any]:
        """Free key-value metadata."""
        ...

    def read(
        self, signals: Sequence[str], start_s: float, stop_s: float
    ) -> tuple[FloatArray, FloatArray]:
        """Return samples with ``start_s <= t < stop_s`` (relative), as ``(t_s, data)``."""
        ...


@dataclass
class ArraySource:
    """Uniformly sampled arrays held in memory."""

    suspension: str
    sample_rate_hz: float
    data: dict[str, FloatArray]
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def signals(self) -> tuple[str, ...]:
        """Signal names."""
        return tuple(self.data)

    @property
    def n_samples(self) -> int:
        """Samples per signal."""
        return min((len(v) for v in self.data.values()), default=0)

    @property
    def duration_s(self) -> float:
        """Length in seconds."""
        return self.n_samples / self.sample_rate_hz

    def read(
        self, signals: Sequence[str], start_s: float, stop_s: float
    ) -> tuple[FloatArray, FloatArray]:
        """Return samples with ``start_s <= t < stop_s``, as ``(t_s, data)``."""
        fs = self.sample_rate_hz
        i0 = max(0, int(np.ceil(start_s * fs - 1e-9)))
        i1 = min(self.n_samples, int(np.ceil(stop_s * fs - 1e-9)))
        i1 = max(i0, i1)
        t = np.arange(i0, i1) / fs
        if not signals:
            return t, np.zeros((0, i1 - i0))
        return t, np.vstack([self.data[s][i0:i1] for s in signals]).astype(np.float64)


def save_arrays(
    path: Path,
    *,
    suspension: str,
    sample_rate_hz: float,
    data: Mapping[str, FloatArray],
    metadata: Mapping[str, Any] | None = None,
) -> None:
    """Write an :class:`ArraySource` to ``path`` (``.npz``, no pickles)."""
    meta = {"suspension": suspension, "sample_rate_hz": sample_rate_hz, **(metadata or {})}
    arrays = {k: np.asarray(v, dtype=np.float64) for k, v in data.items()}
    with path.open("wb") as fh:
        np.savez(fh, _meta=np.array(json.dumps(meta)), **arrays)  # type: ignore[arg-type]


def _load_arrays(path: Path) -> ArraySource:
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["_meta"]))
            data = {k: np.asarray(z[k], dtype=np.float64) for k in z.files if k != "_meta"}
    except (OSError, ValueError, KeyError) as exc:
        raise InvalidInputError(f"{path.name} is not a readable array recording: {exc}") from None
    return ArraySource(
        suspension=str(meta.get("suspension", "")),
        sample_rate_hz=float(meta["sample_rate_hz"]),
        data=data,
        metadata={k: v for k, v in meta.items() if k not in {"suspension", "sample_rate_hz"}},
    )


class McapSource:
    """A recording opened with :func:`recordings.open_recording`."""

    def __init__(self, path: Path, *, mapping: Mapping[str, str] | None = None) -> None:
        try:
            self._rec = recordings.open_recording(path, mapping=mapping)
        except recordings.RecordingError as exc:
            raise InvalidInputError(f"{path.name} is not a readable recording: {exc}") from None
        sus = list(self._rec.suspensions)
        self.suspension: str = str(sus[0]) if sus else ""
        self.sample_rate_hz: float = float(self._rec.sample_rate_hz)
        self.duration_s: float = float(self._rec.duration_s)
        self.signals: tuple[str, ...] = tuple(self._rec.signals)
        self.metadata: dict[str, Any] = dict(self._rec.metadata or {})

    def read(
        self, signals: Sequence[str], start_s: float, stop_s: float
    ) -> tuple[FloatArray, FloatArray]:
        """Return samples with ``start_s <= t < stop_s`` (relative), as ``(t_s, data)``."""
        t, data = self._rec.read(list(signals), start_s=start_s, stop_s=stop_s)
        t = np.asarray(t, dtype=np.float64)
        data = np.asarray(data, dtype=np.float64)
        return t, data


def open_source(path: Path, *, mapping: Mapping[str, str] | None = None) -> SignalSource:
    """Open a stored recording by its file type.

    ``mapping`` (signal name -> ``topic.field``) reads an MCAP file written by another
    tool (CONTRACT section 1); the server's own ``.npz`` arrays take none.
    """
    if path.suffix == ".npz":
        if mapping:
            raise InvalidInputError(f"{path.name}: a signal mapping applies to MCAP files only")
        return _load_arrays(path)
    return McapSource(path, mapping=mapping)
