"""Property: any finite floats, any block partition and chunking, read back bit for bit."""

from __future__ import annotations

import itertools
import os
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rec_helpers import SIGNALS, T0_NS

from recordings import RecordingWriter, open_recording

# Per-test settings (a profile is global and belongs to whoever loads it): deterministic
# under CI, as ARCHITECTURE.md asks.
CI = os.environ.get("CI") == "true"

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(
    max_examples=25,
    derandomize=CI,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    values=st.lists(st.tuples(*([finite] * 6)), min_size=1, max_size=80),
    cuts=st.lists(st.integers(min_value=1, max_value=79), max_size=4),
    chunk_s=st.sampled_from([0.02, 0.1, 1.0, 5.0]),
)
def test_any_floats_round_trip_exactly(
    values: list[tuple[float, ...]], cuts: list[int], chunk_s: float
) -> None:
    arr = np.array(values, dtype=np.float64).T  # (6, n)
    n = arr.shape[1]
    edges = sorted({0, n, *(c for c in cuts if c < n)})
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "p.mcap"
        with RecordingWriter(
            path, suspension="WE", sample_rate_hz=50, chunk_duration_s=chunk_s
        ) as w:
            for a, b in itertools.pairwise(edges):
                w.write_block(
                    T0_NS + a * 20_000_000, {s: arr[i, a:b] for i, s in enumerate(SIGNALS)}
                )
        rec = open_recording(path)
        t_s, data = rec.read(list(SIGNALS), on_timing="ignore")
    assert data.shape == arr.shape
    # bit for bit, including -0.0 and subnormals
    assert data.view(np.int64).tolist() == arr.view(np.int64).tolist()
    np.testing.assert_allclose(t_s, np.arange(n) * 0.02, atol=1e-9)
