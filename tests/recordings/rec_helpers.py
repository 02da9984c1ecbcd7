"""Helpers writing small recordings for the recordings tests (a unique module name)."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from recordings import RecordingWriter

T0_NS = 1_767_225_600_000_000_000  # 2026-01-01T00:00:00Z
SIGNALS = ("xCorr", "zCorr", "tyCorr", "xLvdt", "zLvdt", "tyLvdt")


def make_signals(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {k: rng.standard_normal(n) * 10.0 ** rng.integers(-7, 2) for k in SIGNALS}


def write_recording(
    path: Path,
    n: int = 500,
    *,
    seed: int = 0,
    fs: float = 50.0,
    chunk_duration_s: float = 1.0,
    blocks: int = 1,
) -> dict[str, np.ndarray]:
    sig = make_signals(n, seed)
    with RecordingWriter(
        path,
        suspension="WE",
        sample_rate_hz=fs,
        metadata={"excitation": "xCorr", "description": "test"},
        chunk_duration_s=chunk_duration_s,
    ) as w:
        edges = np.linspace(0, n, blocks + 1).astype(int)
        for a, b in itertools.pairwise(edges):
            w.write_block(T0_NS + round(a * 1e9 / fs), {k: v[a:b] for k, v in sig.items()})
    return sig
