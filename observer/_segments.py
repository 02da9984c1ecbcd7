"""Segments of input-output data for :func:`observer.n4sid`: shapes, counts, finite values."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.signal as sig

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


def _check_content(us: list[FloatArray], ys: list[FloatArray]) -> list[str]:
    """Refuse data that cannot identify anything; return warnings for doubtful data.

    Error: an output channel constant over every segment. Warnings: an input constant
    over every segment (kept, so that the model's inputs are the caller's), an output
    that is an exact copy (up to scale and offset) of another, fewer than 1000 samples,
    an input far from white (Welch spectral flatness below 0.05: modes outside its band
    are not identified).
    """
    warn: list[str] = []
    for name, segs in (("u", us), ("y", ys)):
        X = np.hstack([s - s.mean(axis=1, keepdims=True) for s in segs])
        scale = np.max(np.abs(np.hstack(segs)), axis=1)
        rms = np.sqrt(np.mean(X**2, axis=1))
        for j in np.nonzero(rms <= 1e-12 * np.maximum(scale, 1e-300))[0]:
            if name == "y":
                raise IdentificationError(
                    f"output channel {j} is constant: it carries nothing to identify "
                    f"(a dead sensor?); remove it"
                )
            warn.append(f"input {j} is constant: it excites nothing and its B column is 0")
    Y = np.hstack([s - s.mean(axis=1, keepdims=True) for s in ys])  # no constant row now
    Yn = Y / np.sqrt(np.sum(Y**2, axis=1, keepdims=True))
    corr = np.abs(Yn @ Yn.T)
    for a, b in zip(*np.nonzero(np.triu(corr, 1) > 1.0 - 1e-10), strict=True):
        warn.append(
            f"output {b} is a copy of output {a} (correlation {corr[a, b]:.12f}): "
            f"it adds no information"
        )
    n_total = sum(s.shape[1] for s in us)
    if n_total < 1000:
        warn.append(
            f"only {n_total} samples: the order, the damping and the fit figures are "
            f"uncertain (1000 samples or more recommended)"
        )
    for ch in range(us[0].shape[0]):
        flat = []
        for s in us:
            x = s[ch] - s[ch].mean()
            if x.size >= 64 and np.any(x != 0):
                P = _welch_shape(x, min(256, x.size // 4))[1:]
                flat.append(float(np.exp(np.mean(np.log(np.maximum(P, 1e-300)))) / np.mean(P)))
        if flat and max(flat) < 0.05:
            warn.append(
                f"input {ch} is far from white (spectral flatness {max(flat):.3f}): "
                f"modes outside its band are not identified"
            )
    return warn


def _welch_shape(x: FloatArray, nper: int) -> FloatArray:
    """Welch's one-sided spectrum of ``x`` up to a constant factor, all segments at once.

    The same estimate as ``scipy.signal.welch(x, nperseg=nper)`` (periodic Hann window,
    half overlap, each segment's mean removed) without its per-segment Python loop, which
    cost 0.1 s of CPU on a 90,000-sample input for a number whose scale does not matter.
    """
    segs = np.lib.stride_tricks.sliding_window_view(x, nper)[:: nper // 2]
    segs = segs - segs.mean(axis=1, keepdims=True)
    P = np.mean(np.abs(np.fft.rfft(segs * sig.get_window("hann", nper), axis=1)) ** 2, axis=0)
    P[1 : (nper + 1) // 2] *= 2.0  # one-sided: every bin but DC and Nyquist counted twice
    out: FloatArray = P
    return out
