"""The GLR frequency detector through the alarm engine, on estimates at the physics bound.

The estimates are those of an estimator at the bound for the tuning plant 201's IP-x
(``superattenuator_plant(201)``: 0.0418 Hz, damping 0.0219 open loop, 0.0714 with the damping
loops closed), from 900 s windows every 90 s (the pipeline's rule): each is the mean of the
drift over its window plus noise correlated as overlapping windows are (a moving sum of
white noise over 10 estimates), of one-sigma ``sqrt(zeta / (2 pi f W))``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from server.services.alarms import AlarmDB, AlarmEngine, Thresholds

F, W, DT = 0.0418, 900.0, 90.0
ZETA = {"open": 0.0219, "closed": 0.0714}
WATCHED = 12 * 3600.0  # the mode watched for 12 h before the drift (operation)


def _estimates(loops: str, hours_after: float, shift: float, seed: int) -> np.ndarray:
    """Relative frequency estimates (times from 0) with a ramp of ``shift`` over 30 min."""
    rng = np.random.default_rng(seed)
    t = np.arange(W, WATCHED + hours_after * 3600.0, DT)
    sig = math.sqrt(ZETA[loops] / (2 * math.pi * F * W))
    w = rng.standard_normal(t.size + 9)
    noise = np.convolve(w, np.ones(10) / math.sqrt(10), mode="valid") * sig
    tau = t[:, None] - W + np.linspace(0.0, W, 32)[None, :] - WATCHED
    level = shift * np.clip(tau / 1800.0, 0.0, 1.0).mean(axis=1)
    return np.column_stack([t, level + noise, np.full(t.size, sig)])


def _first_fire(db: AlarmDB, loops: str, est: np.ndarray, statistic: str) -> float:
    """Session time of the first firing frequency alarm, from the drift's onset (inf: none)."""
    th = Thresholds(reference_period_s=900.0, frequency_statistic=statistic)  # type: ignore[arg-type]
    eng = AlarmEngine(db, f"s-{statistic}-{loops}-{id(est)}", th)
    z = ZETA[loops]
    for t, rel, sig in est:
        eng.observe_mode(t, "m", 0, "frequency", F * (1 + rel), F, F * sig, W)
        # the damping as operated, the model's the open-loop one (the gate's case)
        eng.observe_mode(t, "m", 0, "damping", z * 1.05, ZETA["open"], 0.2 * z, W)
    fired = [a.fired_s for a in eng.list() if a.kind == "frequency" and a.fired_s is not None]
    assert eng.trackable("m", 0)
    return min(fired, default=math.inf) - WATCHED


@pytest.fixture
def db(tmp_path: Path) -> AlarmDB:
    return AlarmDB(tmp_path / "alarms.sqlite")


def test_stationary_eight_hours_raise_no_glr_alarm(db: AlarmDB) -> None:
    for loops, seed in (("open", 1), ("closed", 2)):
        est = _estimates(loops, 8.0 - WATCHED / 3600, 0.0, seed)  # 8 h from the start
        assert _first_fire(db, loops, est, "glr") == math.inf


def test_closed_loop_ip_drift_fires_within_three_hours(db: AlarmDB) -> None:
    """The issue's closed-loop floor, on the tuning plant: -3 % over 30 min, within 3 h.

    An estimator at the bound needs 151 min here without noise
    (``bench/detection_runs.glr_bound_delay``); with it, the median of five draws is within
    the floor (they ranged 100-184 min).
    """
    delays = [
        _first_fire(db, "closed", _estimates("closed", 4.0, -0.03, s), "glr") for s in range(5)
    ]
    assert all(d >= 0 for d in delays), delays
    assert float(np.median(delays)) <= 3 * 3600.0, delays


def test_glr_fires_sooner_than_the_cusum_on_the_same_estimates(db: AlarmDB) -> None:
    """Open loop: the GLR learns the baseline from the 12 h before, the CUSUM from 900 s.

    At the bound the GLR needs 60 min, the CUSUM 87 min (the bound delays of the bench).
    """
    glr, cusum = [], []
    for s in range(5):
        est = _estimates("open", 3.0, -0.03, 10 + s)
        glr.append(_first_fire(db, "open", est, "glr"))
        cusum.append(_first_fire(db, "open", est, "cusum"))
    assert float(np.median(glr)) <= 75 * 60.0, glr
    assert float(np.median(glr)) < float(np.median(cusum)), (glr, cusum)
