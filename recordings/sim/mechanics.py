"""The superattenuator's mechanics: mass and stiffness, modes, damping, coils and LVDTs.

Fifteen degrees of freedom:

* the inverted pendulum (IP): the top ring on three legs at 120 degrees, each leg's flex
  joint a 2-D bending stiffness with its own radial/tangential anisotropy and a small
  angular placement error, so that the ring's (x, z, ty) stiffness matrix is not diagonal
  and x, z and yaw couple; the load's weight is an anti-spring ``-M g / L`` on x and z
  (Losurdo et al., Rev. Sci. Instrum. 70, 2507, 1999, eq. 1, p. 2508);
* the chain of filters hanging from the top ring as a chain of pendulums in x and z
  (stiffness ``g M_below / l`` between stages; the clamps make the effective wire length
  differ slightly in x and z), and as a chain of torsion stages in yaw;
* pinwheel coil actuators and LVDTs at the top ring, three of each at 120 degrees acting
  and sensing tangentially, combined into virtual drives (xCorr, zCorr, tyCorr) and virtual
  readouts (xLvdt, zLvdt, tyLvdt) with the nominal geometry, while the true gains and angles
  carry calibration errors.

Modes come from the generalized eigenproblem ``K phi = w^2 M phi``; each is given a
modal damping ratio (IP modes are damped by eddy currents, the chain's are high-Q),
``C = M Phi diag(2 zeta w) Phi^T M``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
import scipy.linalg as la
from numpy.typing import ArrayLike

from observer import FloatArray

from ..errors import RecordingError

__all__ = ["G_MS2", "N_STAGES", "Mechanics", "PlantParameters", "build_mechanics", "chain_matrices"]


G_MS2: Final = 9.81
N_STAGES: Final = 5


@dataclass(frozen=True)
class PlantParameters:
    """Physical parameters (SI units) of the superattenuator model; defaults are Virgo-like."""

    stage_mass_kg: tuple[float, ...] = (500.0, 250.0, 250.0, 250.0, 250.0)
    stage_inertia_kgm2: tuple[float, ...] = (150.0, 50.0, 50.0, 50.0, 50.0)
    wire_length_x_m: tuple[float, ...] = (1.0, 0.5, 0.3, 0.2)
    wire_length_z_m: tuple[float, ...] = (0.86, 0.43, 0.26, 0.17)
    torsion_stiffness_nm_rad: tuple[float, ...] = (150.0, 200.0, 200.0, 200.0)
    ip_leg_length_m: float = 6.0
    ip_leg_radius_m: float = 0.35
    ip_net_stiffness_n_m: float = 95.0  # flex stiffness left over the anti-spring, per axis
    ip_anisotropy: float = 0.012  # leg radial/tangential stiffness spread (fraction)
    ip_leg_angle_error_rad: float = 0.02
    ip_temperature_coefficient_per_k: float = -6e-4  # flex stiffness, 1/K
    actuator_radius_m: float = 0.5
    sensor_radius_m: float = 0.5
    calibration_gain_error: float = 0.04
    calibration_angle_error_rad: float = 0.015
    ip_damping_ratio: float = 0.045
    ip_yaw_damping_ratio: float = 0.025
    chain_q_at_1hz: float = 110.0
    lvdt_noise_m: float = 3e-8
    lvdt_noise_rad: float = 6e-8
    ground_microseism_m: float = 4e-7
    ground_microseism_hz: float = 0.25
    ground_yaw_rad: float = 3e-8
    # top-ring accelerometers (three tangential at 120 degrees, like the LVDTs)
    accelerometer_radius_m: float = 0.45
    acc_noise_asd_ms2: float = 1e-8  # white floor, m/s^2/sqrt(Hz)
    acc_noise_asd_rads2: float = 2e-8  # yaw combination's floor, rad/s^2/sqrt(Hz)
    acc_noise_corner_hz: float = 0.1  # below it the noise rises as 1/f (amplitude)
    ring_tilt_per_leg_tilt: float = 1e-3  # ring tilt over the legs' tilt (x - ground) / L


@dataclass(frozen=True, eq=False)
class Mechanics:
    """Mass and stiffness over the 15 degrees of freedom, the IP's net stiffness, the coils.

    Attributes
    ----------
    M, K : (15, 15) arrays
    K_ip_net : (3, 3) array
        The ring's (x, z, ty) stiffness from the legs, net of the anti-spring.
    top : (3,) list of int
        Indices of the ring's x, z, ty among the degrees of freedom.
    drive : (3, 3) array
        Virtual drive to generalized force on the ring (true coils, nominal combination).
    readout : (3, 3) array
        Ring (x, z, ty) to virtual readout (true LVDTs, nominal combination).
    acc_readout : (3, 3) array
        Ring acceleration (x, z, ty) to virtual accelerometer readout (true accelerometers,
        nominal combination); their calibration errors are drawn from their own stream,
        so adding them left every LVDT and coil draw of a seed as it was.
    """

    M: FloatArray
    K: FloatArray
    K_ip_net: FloatArray
    top: list[int]
    drive: FloatArray
    readout: FloatArray
    acc_readout: FloatArray


def chain_matrices(
    masses_kg: ArrayLike, lengths_m: ArrayLike, g_ms2: float = G_MS2
) -> tuple[FloatArray, FloatArray]:
    """Mass and stiffness matrices of a chain of pendulums hanging from a fixed point.

    Stage ``j`` hangs by a wire of length ``l_j`` from stage ``j - 1`` (stage ``-1`` is the
    suspension point); for small angles the wire's restoring stiffness is the weight it
    carries over its length, ``k_j = g sum_{i>=j} m_i / l_j`` (a single pendulum:
    ``w^2 = g / l``).

    Parameters
    ----------
    masses_kg : (n,) sequence
    lengths_m : (n,) sequence

    Returns
    -------
    M, K : (n, n) arrays
    """
    m = np.asarray(masses_kg, dtype=np.float64)
    lengths = np.asarray(lengths_m, dtype=np.float64)
    if m.shape != lengths.shape or m.ndim != 1 or np.any(m <= 0) or np.any(lengths <= 0):
        raise RecordingError("chain_matrices needs positive masses and lengths of equal length")
    n = m.size
    below = np.cumsum(m[::-1])[::-1]
    k = g_ms2 * below / lengths
    K = np.zeros((n, n))
    for j in range(n):
        K[j, j] += k[j]
        if j > 0:
            K[j - 1, j - 1] += k[j]
            K[j - 1, j] -= k[j]
            K[j, j - 1] -= k[j]
    return np.diag(m), K


def _lever(p: FloatArray) -> FloatArray:
    """Displacement of point p of the ring for (x, z, ty): rows (along x, along z)."""
    return np.array([[1.0, 0.0, -p[1]], [0.0, 1.0, p[0]]])


def _ring_points(radius: float, angles: FloatArray) -> list[FloatArray]:
    return [radius * np.array([math.cos(a), math.sin(a)]) for a in angles]


def _tangential_matrix(radius: float, angles: FloatArray, gains: FloatArray) -> FloatArray:
    """Rows: each tangential device's reading of (x, z, ty) of the ring (pinwheel)."""
    rows = []
    for p, a, g in zip(_ring_points(radius, angles), angles, gains, strict=True):
        t = np.array([-math.sin(a), math.cos(a)])
        rows.append(g * (t @ _lever(p)))
    return np.array(rows)


def _ip_stiffness(
    pr: PlantParameters, rng: np.random.Generator, nominal: FloatArray, temperature_k: float
) -> tuple[FloatArray, float]:
    """Return the legs' (x, z, ty) stiffness on the ring and the anti-spring ``M g / L``."""
    m_total = float(np.sum(pr.stage_mass_kg))
    # IP legs: lateral flex stiffness so that the net (flex minus anti-spring) is small
    antispring = m_total * G_MS2 / pr.ip_leg_length_m
    k_leg = (antispring + pr.ip_net_stiffness_n_m) / 3.0  # three legs share each axis
    k_leg *= 1.0 + pr.ip_temperature_coefficient_per_k * temperature_k
    leg_angles = nominal + pr.ip_leg_angle_error_rad * rng.uniform(-1, 1, 3)
    K_ip = np.zeros((3, 3))
    for p, a in zip(_ring_points(pr.ip_leg_radius_m, leg_angles), leg_angles, strict=True):
        kr, kt = k_leg * (1 + pr.ip_anisotropy * rng.uniform(-1, 1, 2))
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        k2 = rot @ np.diag([kr, kt]) @ rot.T
        J = _lever(p)
        K_ip += J.T @ k2 @ J
    return K_ip, antispring


def _hang(Kc: FloatArray, below_kg: float, first_length_m: float) -> FloatArray:
    """Stiffness of a chain hanging from stage 0: the first wire joins stages 0 and 1."""
    n = N_STAGES
    k1 = G_MS2 * below_kg / first_length_m
    out = np.zeros((n, n))
    out[1:, 1:] = Kc
    out[0, 0] += k1
    out[0, 1] -= k1
    out[1, 0] -= k1
    return out


def _torsion_chain(kt: FloatArray) -> FloatArray:
    n = N_STAGES
    Kty = np.zeros((n, n))
    for j in range(1, n):
        k = kt[j - 1]
        Kty[j, j] += k
        Kty[j - 1, j - 1] += k
        Kty[j, j - 1] -= k
        Kty[j - 1, j] -= k
    return Kty


def build_mechanics(params: PlantParameters, rng_seed: int, temperature_k: float) -> Mechanics:
    """Assemble the mechanics; ``rng_seed`` draws the legs' and the coils' and LVDTs' errors.

    Parameters
    ----------
    params : PlantParameters
    rng_seed : int
    temperature_k : float
        Temperature offset of the IP flex joints, K.

    Returns
    -------
    Mechanics
    """
    rng = np.random.default_rng(rng_seed)
    pr = params
    m = np.asarray(pr.stage_mass_kg)
    inertia = np.asarray(pr.stage_inertia_kgm2)
    nominal = np.deg2rad([90.0, 210.0, 330.0])
    K_ip, antispring = _ip_stiffness(pr, rng, nominal, temperature_k)
    K_ip_net = K_ip - np.diag([antispring, antispring, 0.0])
    # chains in x, z (pendulums from stage 0) and yaw (torsion)
    n = N_STAGES
    _, Kx = chain_matrices(m[1:], pr.wire_length_x_m)
    _, Kz = chain_matrices(m[1:], pr.wire_length_z_m)
    below = float(m[1:].sum())
    M = np.diag(np.concatenate([m, m, inertia]))
    K = la.block_diag(
        _hang(Kx, below, pr.wire_length_x_m[0]),
        _hang(Kz, below, pr.wire_length_z_m[0]),
        _torsion_chain(np.asarray(pr.torsion_stiffness_nm_rad)),
    )
    top = [0, n, 2 * n]  # x0, z0, ty0
    K[np.ix_(top, top)] += K_ip_net
    # actuators and sensors: nominal geometry for the virtual combinations, true with errors
    act_angles = nominal + math.pi / 3
    sen_angles = nominal - math.pi / 3
    A_nom = _tangential_matrix(pr.actuator_radius_m, act_angles, np.ones(3))
    S_nom = _tangential_matrix(pr.sensor_radius_m, sen_angles, np.ones(3))
    A_true = _tangential_matrix(
        pr.actuator_radius_m,
        act_angles + pr.calibration_angle_error_rad * rng.uniform(-1, 1, 3),
        1 + pr.calibration_gain_error * rng.uniform(-1, 1, 3),
    )
    S_true = _tangential_matrix(
        pr.sensor_radius_m,
        sen_angles + pr.calibration_angle_error_rad * rng.uniform(-1, 1, 3),
        1 + pr.calibration_gain_error * rng.uniform(-1, 1, 3),
    )
    acc_rng = np.random.default_rng((rng_seed, 0xACC))
    acc_angles = nominal
    Acc_nom = _tangential_matrix(pr.accelerometer_radius_m, acc_angles, np.ones(3))
    Acc_true = _tangential_matrix(
        pr.accelerometer_radius_m,
        acc_angles + pr.calibration_angle_error_rad * acc_rng.uniform(-1, 1, 3),
        1 + pr.calibration_gain_error * acc_rng.uniform(-1, 1, 3),
    )
    return Mechanics(
        M=M,
        K=K,
        K_ip_net=K_ip_net,
        top=top,
        drive=A_true.T @ np.linalg.inv(A_nom.T),  # virtual drive -> generalized force on ring
        readout=np.linalg.inv(S_nom) @ S_true,  # ring (x, z, ty) -> virtual readout
        acc_readout=np.linalg.inv(Acc_nom) @ Acc_true,
    )


def modes_and_damping(
    M: FloatArray, K: FloatArray, params: PlantParameters, damping_scale: FloatArray | None
) -> tuple[FloatArray, FloatArray, FloatArray, list[str], FloatArray]:
    """Modal frequencies, damping ratios, damping matrix, dominant groups, energy fractions.

    The first mode of each group (x, z, ty) is the IP's, damped by ``ip_damping_ratio``
    (``ip_yaw_damping_ratio``); the others are the chain's, with ``Q = chain_q_at_1hz
    f^0.4``.
    """
    w2, Phi = la.eigh(K, M)  # mass-normalised: Phi^T M Phi = I
    if np.any(w2 <= 0):
        raise RecordingError("the plant parameters give an unstable inverted pendulum")
    w = np.sqrt(w2)
    n = N_STAGES
    energy = (Phi**2) * np.diag(M)[:, None]
    part = np.stack([energy[g * n : (g + 1) * n].sum(axis=0) for g in range(3)])
    groups = [("x", "z", "ty")[int(np.argmax(part[:, i]))] for i in range(w.size)]
    zeta = np.empty_like(w)
    seen: dict[str, int] = {}
    for i in range(w.size):  # eigh sorts by frequency
        g = groups[i]
        first = g not in seen
        seen[g] = seen.get(g, -1) + 1
        if first:
            zeta[i] = params.ip_yaw_damping_ratio if g == "ty" else params.ip_damping_ratio
        else:
            q = params.chain_q_at_1hz * (w[i] / (2 * math.pi)) ** 0.4
            zeta[i] = 1.0 / (2.0 * q)
    if damping_scale is not None:
        zeta = zeta * damping_scale
    C = M @ Phi @ np.diag(2 * zeta * w) @ Phi.T @ M
    return w, zeta, C, groups, part
