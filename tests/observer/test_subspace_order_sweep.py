"""n4sid's order choice on simulated structures of known order, 1-30 outputs, 1e3-1e5 samples.

Each case is a random structure whose order is known: lightly damped modal plants
(``tests/helpers/plants.py``, two states per mode, damping 0.5-3 %) and python-control's
``drss`` random stable systems (the oracle for random systems: its order is the state count
it was asked for). 1 % sensor noise. The chosen order must be within one mode (2 states) of
the truth; the tolerance covers a mode that sits at the noise level or outside the band.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from plants import modal_plant, simulate

from observer import n4sid
from observer.types import StateSpaceModel

# (outputs, samples, modes): from one output to thirty, from 1,000 to 100,000 samples
MODAL_CASES = [
    (1, 1000, 2),
    (1, 100_000, 3),
    (3, 10_000, 4),
    (10, 3000, 5),
    (20, 3000, 4),
    (30, 1000, 3),
]


def _modal_case(p: int, n_samples: int, n_modes: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    f_hz = np.sort(rng.uniform(0.3, 4.0, n_modes))
    zeta = rng.uniform(0.005, 0.03, n_modes)
    plant = modal_plant(rng, list(f_hz), list(zeta), n_outputs=p, dt_s=0.05)
    u = rng.standard_normal((1, n_samples))
    return u, simulate(plant, u, rng, noise_rel=0.01)


@pytest.mark.parametrize(("p", "n_samples", "n_modes"), MODAL_CASES)
def test_order_none_finds_the_order_of_a_lightly_damped_structure(
    p: int, n_samples: int, n_modes: int
) -> None:
    u, y = _modal_case(p, n_samples, n_modes, seed=1)
    res = n4sid(u, y, dt_s=0.05, order=None, refine=False)
    assert abs(res.order - 2 * n_modes) <= 2, res.order_reason
    assert "Bauer" in res.order_reason


@pytest.mark.slow
def test_order_none_on_thirty_outputs_and_a_long_record() -> None:
    # 30 outputs, 5,000 samples: the correlations saturate; 6 modes = 12 states
    u, y = _modal_case(30, 5000, 6, seed=1)
    res = n4sid(u, y, dt_s=0.05, order=None, refine=False)
    assert abs(res.order - 12) <= 2, res.order_reason


@pytest.mark.parametrize(
    ("p", "n_samples", "n_states"), [(1, 1000, 3), (3, 10_000, 6), (10, 3000, 5)]
)
def test_order_none_finds_the_order_of_a_random_drss_system(
    p: int, n_samples: int, n_states: int
) -> None:
    rng = np.random.default_rng(2)
    # python-control draws from numpy's global generator: seed it for a fixed system
    np.random.seed(2)  # noqa: NPY002
    sys_ = control.drss(n_states, p, 1, strictly_proper=True)
    plant = StateSpaceModel(
        A=np.asarray(sys_.A),
        B=np.asarray(sys_.B),
        C=np.asarray(sys_.C),
        D=np.zeros((p, 1)),
        dt_s=0.05,
    )
    u = rng.standard_normal((1, n_samples))
    y = simulate(plant, u, rng, noise_rel=0.01)
    res = n4sid(u, y, dt_s=0.05, order=None, refine=False)
    assert abs(res.order - n_states) <= 2, res.order_reason
