"""Segments of input-output data for :func:`observer.n4sid`: shapes, counts, finite values."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .errors import DimensionError, IdentificationError
from .types import FloatArray


def _as_segments(name: str, value: Any) -> list[FloatArray]:
    if isinstance(value, np.ndarray) or not isinstance(value, Sequence):
        raw: list[Any] = [value]
    elif len(value) > 0 and all(np.ndim(v) == 0 for v in value):
        raw = [value]  # one plain list of numbers: one channel
    elif len(value) > 0 and all(np.ndim(v) == 1 for v in value):
        raw = [value]  # a list of channels: one segment
    else:
        raw = list(value)
    if not raw:
        raise IdentificationError(f"{name} holds no segment")
    out = []
    for s, seg in enumerate(raw):
        try:
            arr = np.array(seg, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise DimensionError(f"{name} segment {s} is not numeric: {exc}") from None
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2:
            raise DimensionError(
                f"{name} segment {s} has shape {arr.shape}, expected (n_channels, n_samples)"
            )
        bad = ~np.isfinite(arr)
        if bad.any():
            ch, k = np.argwhere(bad)[0]
            raise IdentificationError(
                f"{name} segment {s} has a non-finite sample in channel {ch} "
                f"at sample {k}: {arr[ch, k]}"
            )
        out.append(arr)
    return out


def _validate(u: Any, y: Any) -> tuple[list[FloatArray], list[FloatArray]]:
    us = _as_segments("u", u)
    ys = _as_segments("y", y)
    if len(us) != len(ys):
        raise IdentificationError(f"u has {len(us)} segments but y has {len(ys)}")
    m, p = us[0].shape[0], ys[0].shape[0]
    for s, (a, b) in enumerate(zip(us, ys, strict=True)):
        if a.shape[0] != m:
            raise DimensionError(f"u segment {s} has {a.shape[0]} channels, expected {m}")
        if b.shape[0] != p:
            raise DimensionError(f"y segment {s} has {b.shape[0]} channels, expected {p}")
        if a.shape[1] != b.shape[1]:
            raise IdentificationError(
                f"segment {s}: u has {a.shape[1]} samples but y has {b.shape[1]}"
            )
    if m < 1:
        raise DimensionError("u has no input channel; n4sid needs at least one input")
    if p < 1:
        raise DimensionError("y has no output channel")
    return us, ys
