"""The frequency CUSUM's calibrated false-alarm rate, from its run-length calculation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from observer import cusum_arl
from server.services.alarms import AlarmDB, AlarmEngine, Thresholds
from server.services.alarms.detectors import FrequencyCusum

F0 = 0.0418  # an IP mode's frequency, Hz


@pytest.mark.parametrize("window_s", [120.0, 300.0, 900.0])
@pytest.mark.parametrize("sigma_rel", [3e-3, 1e-2, 3e-2])
def test_default_cusum_is_calibrated_to_one_false_alarm_per_mode_per_30_days(
    tmp_path: Path, window_s: float, sigma_rel: float
) -> None:
    """Issue 11: at most 1 false frequency alarm per mode per 30 days, from Siegmund's ARL0."""
    th = Thresholds(reference_period_s=900.0)
    eng = AlarmEngine(AlarmDB(tmp_path / "a.sqlite"), "s", th)
    rng = np.random.default_rng(1)
    for t in np.arange(window_s, 4000.0, max(30.0, window_s / 10)):
        f = F0 * (1 + sigma_rel * rng.standard_normal())
        eng.observe_mode(float(t), "m", 0, "frequency", f, F0, sigma_rel * F0, window_s)
        eng.observe_mode(float(t), "m", 0, "damping", 0.02, 0.02, 2e-3, window_s)
    det = eng._modes[next(k for k in eng._modes if k.kind == "frequency")]
    assert isinstance(det, FrequencyCusum)
    assert det.calibration is not None
    per_day = 86400.0 / window_s  # independent windows a day
    two_sided_per_day = 2.0 * per_day / cusum_arl(det.k, det.h)
    assert two_sided_per_day * 30.0 <= 1.0 + 1e-6
    # and not far below it: the threshold is set at the rate, not beyond it
    assert two_sided_per_day * 30.0 >= 0.5
