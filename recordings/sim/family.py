"""A family of superattenuator-like plants: one seed, one member.

Tuning on one plant and reporting on the same plant hides over-fitting; the family gives
plants a method was not tuned on. A member's parameters are the nominal ones with, for
``variation = 1``:

* stiffnesses (the IP's net stiffness, every wire length, every torsion stage, the legs'
  radius for yaw) moved so that each element's own frequency changes by up to +-10 %;
* the couplings (the legs' anisotropy and placement errors) and the calibration errors of
  the coils and LVDTs between 0.6 and 1.4 times their nominal spread;
* the IP's damping ratio between 0.4 and 1 times nominal (Q 11 to 28), the yaw IP's
  between 0.6 and 1.2 times (Q 17 to 33) and the chain's Q between 0.7 and 1.4 times.

:func:`~recordings.sim.plant.superattenuator_plant` redraws (from the same seeded stream)
a member whose mode frequencies leave +-15 % of the nominal plant of the same seed.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .mechanics import PlantParameters

__all__ = ["FREQUENCY_SPREAD", "family_parameters"]

FREQUENCY_SPREAD = 0.15  # the bound on every mode's frequency, relative to nominal


def _log_uniform(rng: np.random.Generator, lo: float, hi: float, variation: float) -> float:
    """Return a log-uniform factor in ``[lo, hi]``, shrunk towards 1 by ``variation``."""
    return math.exp(variation * rng.uniform(math.log(lo), math.log(hi)))


def family_parameters(
    base: PlantParameters, rng: np.random.Generator, variation: float
) -> PlantParameters:
    """Draw one member's parameters around ``base``.

    Parameters
    ----------
    base : PlantParameters
        The nominal parameters.
    rng : numpy.random.Generator
        The member's stream (seeded by the plant's seed).
    variation : float
        0 gives ``base``; 1 the family's full spread (module docstring).

    Returns
    -------
    PlantParameters
    """
    v = variation

    def freq() -> float:  # a stiffness factor for a frequency within +-10 %
        return float((1.0 + 0.10 * v * rng.uniform(-1, 1)) ** 2)

    return dataclasses.replace(
        base,
        ip_net_stiffness_n_m=base.ip_net_stiffness_n_m * freq(),
        ip_leg_radius_m=base.ip_leg_radius_m * math.sqrt(freq()),
        wire_length_x_m=tuple(x / freq() for x in base.wire_length_x_m),
        wire_length_z_m=tuple(z / freq() for z in base.wire_length_z_m),
        torsion_stiffness_nm_rad=tuple(k * freq() for k in base.torsion_stiffness_nm_rad),
        ip_anisotropy=base.ip_anisotropy * _log_uniform(rng, 0.6, 1.4, v),
        ip_leg_angle_error_rad=base.ip_leg_angle_error_rad * _log_uniform(rng, 0.6, 1.4, v),
        calibration_gain_error=base.calibration_gain_error * _log_uniform(rng, 0.6, 1.4, v),
        calibration_angle_error_rad=(
            base.calibration_angle_error_rad * _log_uniform(rng, 0.6, 1.4, v)
        ),
        ip_damping_ratio=base.ip_damping_ratio * _log_uniform(rng, 0.4, 1.0, v),
        ip_yaw_damping_ratio=base.ip_yaw_damping_ratio * _log_uniform(rng, 0.6, 1.2, v),
        chain_q_at_1hz=base.chain_q_at_1hz * _log_uniform(rng, 0.7, 1.4, v),
    )
