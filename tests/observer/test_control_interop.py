"""python-control interop and the rule that `import observer` does not import control."""

from __future__ import annotations

import subprocess
import sys

import control as ct
import numpy as np
import pytest

from observer import DimensionError, from_control, to_control


def test_round_trip_keeps_matrices_and_names(plant_factory, rng):
    m = plant_factory(rng, n_modes=2, n_inputs=1, n_outputs=3)
    m = type(m)(m.A, m.B, m.C, m.D, m.dt_s, input_names=("xCorr",), output_names=("a", "b", "c"))
    sys_ = to_control(m)
    assert sys_.dt == m.dt_s
    assert list(sys_.input_labels) == ["xCorr"]
    back = from_control(sys_)
    for k in "ABCD":
        assert np.array_equal(getattr(back, k), getattr(m, k))
    assert back.output_names == ("a", "b", "c")
    assert back.dt_s == m.dt_s


def test_transfer_function_is_converted():
    tf = ct.tf([1.0], [1.0, -0.5], 0.1)
    m = from_control(tf)
    assert m.n_states == 1
    assert m.A[0, 0] == pytest.approx(0.5)


def test_continuous_and_unspecified_dt_are_refused():
    with pytest.raises(DimensionError, match="dt=0"):
        from_control(ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]))
    with pytest.raises(DimensionError, match="dt=True"):
        from_control(ct.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], True))


def test_import_observer_does_not_import_control():
    code = "import sys, observer; print('control' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
