"""Source files with known signals for the import tests, written by gwpy itself."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from recordings.importers import channel_map_from_pattern

T0 = 1_400_000_000  # GPS; = 2024-05-17T16:53:02Z (18 leap seconds since 2017-01-01)
CMAP = channel_map_from_pattern("WE")
SIGNALS = list(CMAP)
# Coils at 100 Hz, LVDTs at 500 Hz: two rates, both multiples of the 50 Hz target.
RATES = {s: 100.0 if s.endswith("Corr") else 500.0 for s in SIGNALS}
# Each signal: a slow part (kept) and a fast part above 25 Hz, the target's Nyquist
# frequency (the anti-aliasing filter must remove it).
SLOW = {s: (0.3 + 0.17 * i, 1.0 + 0.1 * i, 0.05 * i) for i, s in enumerate(SIGNALS)}
FAST = {s: (35.0 if RATES[s] == 100.0 else 40.0 + 10 * i) for i, s in enumerate(SIGNALS)}


def slow(signal: str, t_gps: np.ndarray) -> np.ndarray:
    """The part of a signal below the target's Nyquist frequency, at GPS times (s)."""
    f, a, offset = SLOW[signal]
    return a * np.sin(2 * np.pi * f * (t_gps - T0) + 0.3) + offset


def signal(signal: str, t_gps: np.ndarray) -> np.ndarray:
    """The whole signal written to the sources."""
    return slow(signal, t_gps) + 0.3 * np.sin(2 * np.pi * FAST[signal] * (t_gps - T0))


def write_source(
    path: Path,
    start_s: float,
    stop_s: float,
    *,
    rates: Mapping[str, float] = RATES,
    cmap: Mapping[str, str] = CMAP,
    dtype: type = np.float64,
) -> Path:
    """Write the signals over GPS ``[start_s, stop_s)`` as GWF or HDF5 (by suffix) with gwpy."""
    from gwpy.timeseries import TimeSeries, TimeSeriesDict

    d = TimeSeriesDict()
    for sig, ch in cmap.items():
        fs = rates[sig]
        t = start_s + np.arange(round((stop_s - start_s) * fs)) / fs
        x = signal(sig, t).astype(dtype)
        d[ch] = TimeSeries(x, t0=start_s, sample_rate=fs, name=ch, channel=ch)
    if path.suffix == ".gwf":
        d.write(str(path), format="gwf", backend="lalframe")
    else:
        d.write(str(path), format="hdf5", overwrite=True)
    return path
