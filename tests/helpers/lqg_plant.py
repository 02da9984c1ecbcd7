"""The simulator's plant as an innovation model: what an ideal identification would give.

Shared by the LQG tests (observer and server): the plant's discrete model with the
steady-state Kalman gain of its ground motion (white, at its RMS) and LVDT noise, as
bench/lqg.py's ``exact`` model.
"""

from __future__ import annotations

import numpy as np

from observer import StateSpaceModel, steady_state_kalman
from recordings.sim import Plant

__all__ = ["plant_model"]


def plant_model(plant: Plant) -> StateSpaceModel:
    """Return the plant's model with the Kalman gain of its ground motion and LVDT noise."""
    ss = plant.state_space()
    pr = plant.params
    Sg = np.diag(np.array([pr.ground_microseism_m, pr.ground_microseism_m, pr.ground_yaw_rad]) ** 2)
    Q = plant.G_d @ Sg @ plant.G_d.T
    R = plant.S_g @ Sg @ plant.S_g.T + np.diag(plant.lvdt_noise**2)
    S = -plant.G_d @ Sg @ plant.S_g.T  # y = C x - S_g g + n: the ground is in both
    c = 1.0 / float(np.max(np.diag(R)))  # K does not change with a common scale
    Q = Q * c + 1e-10 * float(np.abs(Q * c).max()) * np.eye(Q.shape[0])
    g = steady_state_kalman(ss, process_noise=Q, measurement_noise=R * c, cross_covariance=S * c)
    return StateSpaceModel(
        ss.A, ss.B, ss.C, ss.D, ss.dt_s, K=g.predictor_gain,
        noise_covariance=g.innovation_covariance / c,
        input_names=ss.input_names, output_names=ss.output_names, name="simulator plant",
    )  # fmt: skip
