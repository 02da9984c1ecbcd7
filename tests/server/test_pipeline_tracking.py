"""The pipeline's tracking as the ``modes`` frame shows it: path, reason, and event order."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from srv_helpers import model_document, simulate_plant

from server.services.events import BlockEvent, Event, TrackEvent
from server.services.pipeline import Pipeline, PipelineConfig
from server.services.sources import save_arrays
from server.services.translate import Warmup, estimate, modes_message


class _Alarms:
    """An alarm view with every mode tracked and nothing calibrated yet."""

    def tracking_status(self, model: str, mode: int) -> tuple[bool, str | None]:
        return True, None

    def warming_up(self, model: str, mode: int) -> bool:
        return False

    def limits(
        self, model: str, mode: int, kind: str, reference: float
    ) -> dict[str, list[float]] | None:
        return None


def _run(tmp_path: Path, data: dict[str, np.ndarray]) -> tuple[Pipeline, list[Event]]:
    path = tmp_path / "r.npz"
    save_arrays(path, suspension="WE", sample_rate_hz=10.0, data=data)
    cfg = PipelineConfig(session_id="s", source_path=str(path), models=(("m", model_document()),))
    p = Pipeline(cfg)
    return p, p.advance(1e9, fast=True)


def _frame_of_last_block(p: Pipeline, events: list[Event]) -> dict[int, dict[str, object]]:
    """The ``modes`` frame the session builds on the last block, from the events before it."""
    refs = p.info()["models"][0]["modes"]
    ref_hz = {r["index"]: r["frequency_hz"] for r in refs}
    est = {}
    last: BlockEvent | None = None
    for ev in events:
        if isinstance(ev, TrackEvent):
            est[ev.mode] = estimate(ev, ref_hz[ev.mode])
        elif isinstance(ev, BlockEvent):
            last = ev
    assert last is not None
    msg = modes_message(last, refs, est, _Alarms(), Warmup(0.0, 120.0))
    return {m.index: m.model_dump() for m in msg.modes}


def test_constant_coil_signals_take_the_outputs_only_path_and_say_so(tmp_path: Path) -> None:
    data = simulate_plant(400.0, seed=2)
    data["xCorr"] = np.full_like(data["xCorr"], 0.3)  # a coil driver stuck at an offset
    p, events = _run(tmp_path, data)
    tracks = [e for e in events if isinstance(e, TrackEvent)]
    assert tracks
    assert {e.method for e in tracks} == {"whittle"}
    assert all("coil signals are constant" in e.path for e in tracks)
    rows = _frame_of_last_block(p, events)
    for row in rows.values():
        assert row["method"] == "whittle"
        assert "coil signals are constant" in str(row["outputs_only_reason"])
    # the plant's modes are there to track from the outputs alone
    assert any(row["frequency_hz"] is not None for row in rows.values())


def test_a_blocks_estimates_come_before_its_block_event(tmp_path: Path) -> None:
    """The session builds a block's ``modes`` row on its block event: the estimates of that
    block must already be in, or the row stays one estimate behind the trend history (for
    good after the last block of a replay)."""
    p, events = _run(tmp_path, simulate_plant(300.0, seed=4))
    last_track = max(k for k, e in enumerate(events) if isinstance(e, TrackEvent))
    after = [e for e in events[last_track:] if isinstance(e, BlockEvent)]
    assert after, "no block event after the last estimate: its row would never show it"
    assert after[0].t == events[last_track].t
    rows = _frame_of_last_block(p, events)
    newest = {e.mode: e for e in events if isinstance(e, TrackEvent)}
    for mode, ev in newest.items():
        if math.isfinite(ev.frequency_hz):
            assert rows[mode]["frequency_hz"] == ev.frequency_hz


@pytest.mark.slow
def test_a_drive_switched_on_midway_moves_to_the_input_output_fit_without_a_shift(
    tmp_path: Path,
) -> None:
    """Ambient first, then a calibration drive: the tracker adapts (outputs only, then the
    ARX on the drive) and the frequency does not jump with the change of drive."""
    data = simulate_plant(900.0, seed=6)
    n = data["xCorr"].size
    on = n // 2
    amb = simulate_plant(900.0, seed=7)
    # the first half: ambient forcing only (no drive, the coil signal is zero)
    x = data["xCorr"].copy()
    x[:on] = 0.0
    for k in ("xLvdt", "zLvdt"):
        data[k] = np.concatenate([amb[k][:on], data[k][on:]])
    data["xCorr"] = x
    p, events = _run(tmp_path, data)
    mode0 = p.info()["models"][0]["modes"][0]
    f_ref = mode0["frequency_hz"]
    tracks = [e for e in events if isinstance(e, TrackEvent) and e.mode == mode0["index"]]
    before = [e for e in tracks if e.t <= on / 10.0]
    after = [e for e in tracks if e.t - e.window_s >= on / 10.0]
    assert before
    assert after
    assert {e.method for e in before} == {"whittle"}
    assert all(e.path.startswith("the coil signals are constant") for e in before)
    assert {e.method for e in after} == {"arx"}
    assert all(e.path == "" for e in after)
    fb = np.array([e.frequency_hz for e in before if math.isfinite(e.frequency_hz)])
    fa = np.array([e.frequency_hz for e in after if math.isfinite(e.frequency_hz)])
    sigma = before[-1].frequency_sigma_hz  # the outputs-only limit of one window
    assert abs(np.median(fb) - f_ref) < 3 * sigma
    assert abs(np.median(fa) - f_ref) < 3 * sigma
    assert abs(np.median(fa) - np.median(fb)) < 3 * sigma
