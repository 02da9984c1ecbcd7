"""A physically built model of a Virgo superattenuator seen from the IP top ring.

Fifteen degrees of freedom, thirty states:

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
  carry calibration errors;
* ground motion with a microseismic peak entering through the IP legs' base, which the
  LVDTs (ring relative to ground) also see directly; white LVDT readout noise.

Modes come from the generalized eigenproblem ``K phi = w^2 M phi``; each is given a
modal damping ratio (IP modes are damped by eddy currents, the chain's are high-Q),
``C = M Phi diag(2 zeta w) Phi^T M``. Discrete time is the zero-order hold at 50 Hz. The
time-domain simulation diagonalises the discrete state matrix and runs one first-order
``lfilter`` per mode; time-varying scenarios re-discretise the plant piecewise (the state is
carried exactly across the pieces).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Literal, get_args

import numpy as np
import scipy.linalg as la
import scipy.signal as sig
from numpy.typing import ArrayLike, NDArray

from observer import FloatArray, StateSpaceModel

from .errors import RecordingError
from .writer import RecordingWriter

__all__ = [
    "DemoSet",
    "Plant",
    "PlantMode",
    "Scenario",
    "Simulation",
    "chain_matrices",
    "mode_snr_db",
    "simulate_ambient",
    "simulate_experiment",
    "superattenuator_plant",
    "write_demo",
    "write_simulation",
]

G_MS2: Final = 9.81
INPUT_NAMES: Final = ("xCorr", "zCorr", "tyCorr")
OUTPUT_NAMES: Final = ("xLvdt", "zLvdt", "tyLvdt")
DEMO_T0_NS: Final = 1_767_261_600_000_000_000  # 2026-01-01T10:00:00Z
N_STAGES: Final = 5

ScenarioName = Literal[
    "stationary",
    "temperature_drift",
    "damping_change",
    "sensor_gain_step",
    "dead_sensor",
    "frequency_step",
]
SCENARIOS: Final[tuple[str, ...]] = get_args(ScenarioName)


# --------------------------------------------------------------------------- parameters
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


@dataclass(frozen=True)
class PlantMode:
    """One analytic mode of the plant.

    Attributes
    ----------
    index : int
        Position sorted by frequency.
    name : str
        ``IP-x``, ``IP-z``, ``IP-ty``, ``chain-x1`` ... by the dominant degree of freedom.
    frequency_hz : float
        Undamped natural frequency ``w / 2 pi`` of ``K phi = w^2 M phi``.
    damping_ratio : float
    dof : {"x", "z", "ty"}
        The group holding most of the mode's kinetic energy.
    participation : (3,) array
        Fraction of the kinetic energy in x, z, ty.
    """

    index: int
    name: str
    frequency_hz: float
    damping_ratio: float
    dof: str
    participation: tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class Plant:
    """The superattenuator model: matrices, state space and analytic modes.

    Attributes
    ----------
    M, K, C : (15, 15) arrays
        Mass, stiffness and damping matrices over ``dof_names``.
    A_c : (30, 30) array
        Continuous state matrix over ``[q, dq/dt]``.
    B_c : (30, 3) array
        Virtual drives (N, N, N m) to state derivative.
    G_c : (30, 3) array
        Ground displacement (m, m, rad) to state derivative.
    C_y : (3, 30) array
        State to virtual LVDT readout; the readout also holds ``-S_g @ ground``.
    S_g : (3, 3) array
        Ground to virtual readout (the LVDTs read ring minus ground).
    A_d, B_d, G_d : arrays
        Zero-order-hold equivalents at ``sample_rate_hz``.
    modes : tuple of PlantMode
        Sorted by frequency.
    """

    params: PlantParameters
    seed: int
    dof_names: tuple[str, ...]
    M: FloatArray
    K: FloatArray
    C: FloatArray
    A_c: FloatArray
    B_c: FloatArray
    G_c: FloatArray
    C_y: FloatArray
    S_g: FloatArray
    sample_rate_hz: float
    A_d: FloatArray
    B_d: FloatArray
    G_d: FloatArray
    modes: tuple[PlantMode, ...]
    lvdt_noise: FloatArray
    ip_temperature_k: float = 0.0
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def dt_s(self) -> float:
        """Sample period, s."""
        return 1.0 / self.sample_rate_hz

    @property
    def n_states(self) -> int:
        """Number of states (30)."""
        return int(self.A_c.shape[0])

    def state_space(self) -> StateSpaceModel:
        """Return the discrete plant from the virtual drives to the virtual readouts."""
        return StateSpaceModel(
            A=self.A_d,
            B=self.B_d,
            C=self.C_y,
            D=np.zeros((3, 3)),
            dt_s=self.dt_s,
            input_names=INPUT_NAMES,
            output_names=OUTPUT_NAMES,
            name="superattenuator plant (truth)",
        )

    def poles_continuous(self) -> NDArray[np.complex128]:
        """Return the analytic continuous poles ``-zeta w +- i w sqrt(1 - zeta^2)``."""
        out = []
        for m in self.modes:
            w = 2 * math.pi * m.frequency_hz
            z = m.damping_ratio
            wd = w * math.sqrt(1 - z * z)
            out += [complex(-z * w, wd), complex(-z * w, -wd)]
        return np.array(out)

    def mode_table(self) -> list[dict[str, Any]]:
        """Return the modes as JSON-ready dicts."""
        return [
            {
                "index": m.index,
                "name": m.name,
                "frequency_hz": m.frequency_hz,
                "damping_ratio": m.damping_ratio,
                "dof": m.dof,
                "participation": list(m.participation),
            }
            for m in self.modes
        ]


# --------------------------------------------------------------------------- mechanics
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


def _build(params: PlantParameters, rng_seed: int, temperature_k: float) -> dict[str, Any]:
    rng = np.random.default_rng(rng_seed)
    pr = params
    m = np.asarray(pr.stage_mass_kg)
    inertia = np.asarray(pr.stage_inertia_kgm2)
    m_total = float(m.sum())
    nominal = np.deg2rad([90.0, 210.0, 330.0])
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
    K_ip_net = K_ip - np.diag([antispring, antispring, 0.0])
    # chains in x, z (pendulums from stage 0) and yaw (torsion)
    n = N_STAGES
    Mx, Kx = chain_matrices(m[1:], pr.wire_length_x_m)
    Mz, Kz = chain_matrices(m[1:], pr.wire_length_z_m)

    def hang(Kc: FloatArray, first_length_m: float) -> FloatArray:
        # the chain hangs from stage 0: the first wire joins stage 0 and stage 1
        k1 = G_MS2 * float(m[1:].sum()) / first_length_m
        out = np.zeros((n, n))
        out[1:, 1:] = Kc
        out[0, 0] += k1
        out[0, 1] -= k1
        out[1, 0] -= k1
        return out

    kt = np.asarray(pr.torsion_stiffness_nm_rad)
    Kty = np.zeros((n, n))
    for j in range(1, n):
        k = kt[j - 1]
        Kty[j, j] += k
        Kty[j - 1, j - 1] += k
        Kty[j, j - 1] -= k
        Kty[j - 1, j] -= k
    M = np.diag(np.concatenate([m, m, inertia]))
    K = la.block_diag(hang(Kx, pr.wire_length_x_m[0]), hang(Kz, pr.wire_length_z_m[0]), Kty)
    del Mx, Mz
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
    drive = A_true.T @ np.linalg.inv(A_nom.T)  # virtual drive -> generalized force on ring
    readout = np.linalg.inv(S_nom) @ S_true  # ring (x, z, ty) -> virtual readout
    return {
        "M": M,
        "K": K,
        "K_ip_net": K_ip_net,
        "top": top,
        "drive": drive,
        "readout": readout,
    }


def _modes_and_damping(
    M: FloatArray, K: FloatArray, params: PlantParameters, damping_scale: FloatArray | None
) -> tuple[FloatArray, FloatArray, FloatArray, list[str], FloatArray]:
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


def _zoh(A: FloatArray, B: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A
    big[:n, n:] = B
    E = la.expm(big * dt)
    return E[:n, :n], E[:n, n:]


def superattenuator_plant(
    seed: int = 0,
    *,
    sample_rate_hz: float = 50.0,
    params: PlantParameters | None = None,
    ip_temperature_k: float = 0.0,
    damping_scale: ArrayLike | None = None,
    frequency_scale: ArrayLike | None = None,
) -> Plant:
    """Build the superattenuator plant (seeded: anisotropy and calibration errors).

    Parameters
    ----------
    seed : int
        Seeds the IP legs' anisotropy and placement and the coil/LVDT calibration errors.
    sample_rate_hz : float
        Rate of the zero-order-hold discretisation, Hz.
    params : PlantParameters, optional
    ip_temperature_k : float
        Temperature offset of the IP flex joints, K (the stiffness changes by
        ``ip_temperature_coefficient_per_k`` per K).
    damping_scale : (15,) sequence, optional
        Multiplies each mode's damping ratio (mode order by frequency).
    frequency_scale : (15,) sequence, optional
        Multiplies each mode's frequency, keeping the mode shapes: the stiffness becomes
        ``M Phi diag(s^2 w^2) Phi^T M`` (mass-normalised ``Phi``).

    Returns
    -------
    Plant
    """
    pr = params or PlantParameters()
    fs = float(sample_rate_hz)
    if not fs > 0:
        raise RecordingError(f"sample_rate_hz must be positive, got {sample_rate_hz}")
    b = _build(pr, seed, ip_temperature_k)
    M, K = b["M"], b["K"]
    if frequency_scale is not None:
        fsc = np.asarray(frequency_scale, dtype=np.float64)
        w2_0, Phi_0 = la.eigh(K, M)
        if fsc.shape != w2_0.shape or not np.all(fsc > 0):
            raise RecordingError(
                f"frequency_scale has shape {fsc.shape}, expected {w2_0.shape} positive factors"
            )
        MP = M @ Phi_0
        K = MP @ np.diag(w2_0 * fsc**2) @ MP.T
        K = 0.5 * (K + K.T)
    scale = None if damping_scale is None else np.asarray(damping_scale, dtype=np.float64)
    w, zeta, C, groups, part = _modes_and_damping(M, K, pr, scale)
    nd = M.shape[0]
    Minv = np.linalg.inv(M)
    A_c = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-Minv @ K, -Minv @ C]])
    top = b["top"]
    F_u = np.zeros((nd, 3))
    F_u[top, :] = b["drive"]
    F_g = np.zeros((nd, 3))
    F_g[top, :] = b["K_ip_net"]  # the legs' base moves with the ground
    B_c = np.vstack([np.zeros((nd, 3)), Minv @ F_u])
    G_c = np.vstack([np.zeros((nd, 3)), Minv @ F_g])
    C_y = np.zeros((3, 2 * nd))
    C_y[:, top] = b["readout"]
    S_g = b["readout"].copy()
    dt = 1.0 / fs
    A_d, BG = _zoh(A_c, np.hstack([B_c, G_c]), dt)
    names: list[str] = []
    counts: dict[str, int] = {}
    for g in groups:
        k = counts.get(g, 0)
        counts[g] = k + 1
        names.append(f"IP-{g}" if k == 0 else f"chain-{g}{k}")
    modes = tuple(
        PlantMode(
            index=i,
            name=names[i],
            frequency_hz=float(w[i] / (2 * math.pi)),
            damping_ratio=float(zeta[i]),
            dof=groups[i],
            participation=(float(part[0, i]), float(part[1, i]), float(part[2, i])),
        )
        for i in range(w.size)
    )
    dofs = tuple(f"{g}{j}" for g in ("x", "z", "ty") for j in range(N_STAGES))
    return Plant(
        params=pr,
        seed=seed,
        dof_names=dofs,
        M=M,
        K=K,
        C=C,
        A_c=A_c,
        B_c=B_c,
        G_c=G_c,
        C_y=C_y,
        S_g=S_g,
        sample_rate_hz=fs,
        A_d=A_d,
        B_d=BG[:, :3],
        G_d=BG[:, 3:],
        modes=modes,
        lvdt_noise=np.array([pr.lvdt_noise_m, pr.lvdt_noise_m, pr.lvdt_noise_rad]),
        ip_temperature_k=ip_temperature_k,
    )


# --------------------------------------------------------------------------- time domain
_EIG_CACHE: dict[
    int, tuple[FloatArray, NDArray[np.complex128], NDArray[np.complex128], NDArray[np.complex128]]
] = {}


def _eig(
    A_d: FloatArray,
) -> tuple[NDArray[np.complex128], NDArray[np.complex128], NDArray[np.complex128]]:
    hit = _EIG_CACHE.get(id(A_d))
    if hit is not None and hit[0] is A_d:
        return hit[1], hit[2], hit[3]
    lam, V = la.eig(A_d)
    Vi = la.inv(V)
    if len(_EIG_CACHE) > 64:
        _EIG_CACHE.clear()
    _EIG_CACHE[id(A_d)] = (A_d, lam, V, Vi)
    return lam, V, Vi


def _mm(a: FloatArray, b: FloatArray) -> FloatArray:
    """Return ``a @ b`` for a small ``a`` and a long ``b`` without BLAS threads.

    On a shared, loaded machine a threaded BLAS spends most of its time contending for
    cores on these thin products (20 s against 1.2 s single-threaded for a 2 h session);
    numpy's own einsum loop is single-threaded and steady.
    """
    out: FloatArray = np.einsum("ij,jk->ik", a, b)
    return out


def _run(A_d: FloatArray, Bu: FloatArray, x0: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Simulate ``x[k+1] = A_d x[k] + w[k]`` for input ``Bu = B u`` of shape (n, N).

    Returns (x (n, N), x at N). One first-order recursion per eigenvalue of ``A_d``
    (``z[k] = lam z[k-1] + w[k-1]``, ``z[0] = z0``), as /work/shared/bench/simulate.py does.
    """
    lam, V, Vi = _eig(A_d)
    # real products: numpy's complex-times-real matmul does not use BLAS
    W = _mm(Vi.real, Bu) + 1j * _mm(Vi.imag, Bu)
    z0 = Vi @ x0
    # v = [z0, w[0], ..., w[N-2]] through 1 / (1 - lam q^-1) gives z[0..N-1]
    v = np.empty_like(W)
    v[:, 0] = z0
    v[:, 1:] = W[:, :-1]
    Z = np.empty_like(W)
    for i in range(lam.size):
        Z[i] = sig.lfilter([1.0], [1.0, -lam[i]], v[i])
    z_end = lam * Z[:, -1] + W[:, -1]
    X = _mm(V.real, np.ascontiguousarray(Z.real)) - _mm(V.imag, np.ascontiguousarray(Z.imag))
    return np.asarray(X, dtype=np.float64), np.asarray((V @ z_end).real, dtype=np.float64)


def _excitation(
    rng: np.random.Generator, n: int, fs: float, band_hz: tuple[float, float]
) -> FloatArray:
    sos = sig.butter(4, band_hz, btype="bandpass", fs=fs, output="sos")
    pad = int(40 * fs / band_hz[0]) if band_hz[0] > 0 else 0
    pad = min(pad, 20000)
    u = sig.sosfilt(sos, rng.standard_normal(n + pad))[pad:]
    return np.asarray(u / u.std(), dtype=np.float64)


def _ground(rng: np.random.Generator, n: int, plant: Plant) -> FloatArray:
    """Ground displacement (3, n): microseismic peak in x, z; a little yaw."""
    fs = plant.sample_rate_hz
    f0 = plant.params.ground_microseism_hz
    sos = sig.butter(2, (0.6 * f0, 1.6 * f0), btype="bandpass", fs=fs, output="sos")
    low = sig.butter(2, 0.05, btype="lowpass", fs=fs, output="sos")
    pad = 4000
    out = np.empty((3, n))
    levels = (
        plant.params.ground_microseism_m,
        plant.params.ground_microseism_m,
        plant.params.ground_yaw_rad,
    )
    for i, level in enumerate(levels):
        white = rng.standard_normal(n + pad)
        peak = sig.sosfilt(sos, white)[pad:]
        drift = sig.sosfilt(low, rng.standard_normal(n + pad))[pad:]
        g = peak / peak.std() + 0.3 * drift / drift.std()
        out[i] = level * g / g.std()
    return out


@dataclass(frozen=True)
class Scenario:
    """What happens during an ambient session.

    Attributes
    ----------
    name : str
        One of ``stationary``, ``temperature_drift``, ``damping_change``,
        ``sensor_gain_step``, ``dead_sensor``, ``frequency_step`` (one mode's frequency
        times ``frequency_factor``, shapes kept; a ramp when ``ramp_s > 0``).
    start_s, ramp_s : float
        When the change begins and how long it takes, s (steps have ``ramp_s = 0``).
    temperature_k : float
        Temperature rise of the IP flex joints (``temperature_drift``), K.
    damping_factor : float
        Factor on the IP modes' damping (``damping_change``).
    gain_factor : float
        Factor on one LVDT readout (``sensor_gain_step``).
    channel : str
        The readout affected (``sensor_gain_step``, ``dead_sensor``).
    mode : int
        The plant mode (index by frequency) whose frequency changes (``frequency_step``).
    frequency_factor : float
        Factor on that mode's frequency (``frequency_step``).
    step_mode : int or None
        With ``temperature_drift``: also multiply this plant mode's frequency by
        ``step_factor`` from ``step_start_s`` to ``step_stop_s`` (the demo's early alarm).
    step_start_s, step_stop_s, step_factor : float
        That extra step's interval (s) and factor.
    """

    name: str = "stationary"
    start_s: float = 900.0
    ramp_s: float = 2400.0
    temperature_k: float = 3.0
    damping_factor: float = 0.4
    gain_factor: float = 1.1
    channel: str = "zLvdt"
    mode: int = 3
    frequency_factor: float = 1.01
    step_mode: int | None = None
    step_start_s: float = 0.0
    step_stop_s: float = math.inf
    step_factor: float = 1.0

    def __post_init__(self) -> None:
        if self.name not in SCENARIOS:
            raise RecordingError(f"unknown scenario {self.name!r} (one of {', '.join(SCENARIOS)})")
        if self.channel not in OUTPUT_NAMES:
            raise RecordingError(f"scenario channel must be one of {OUTPUT_NAMES}")

    def level(self, t_s: FloatArray) -> FloatArray:
        """Return the fraction (0..1) of the change reached at times ``t_s``."""
        if self.ramp_s <= 0:
            return (t_s >= self.start_s).astype(np.float64)
        x = np.clip((t_s - self.start_s) / self.ramp_s, 0.0, 1.0)
        return np.asarray(0.5 - 0.5 * np.cos(np.pi * x), dtype=np.float64)


@dataclass(frozen=True)
class Simulation:
    """A simulated session: signals and their truth.

    Attributes
    ----------
    u : (3, N) array
        Virtual drives xCorr, zCorr, tyCorr (N, N, N m).
    y : (3, N) array
        Virtual readouts xLvdt, zLvdt, tyLvdt (m, m, rad).
    sample_rate_hz : float
    t0_ns : int
        Time of the first sample, ns since the Unix epoch.
    truth : dict
        JSON-ready: plant modes, the scenario and its timeline.
    """

    u: FloatArray
    y: FloatArray
    sample_rate_hz: float
    t0_ns: int
    truth: dict[str, Any]
    excitation: str = "none"

    @property
    def duration_s(self) -> float:
        """Length, s."""
        return float(self.u.shape[1] / self.sample_rate_hz)

    def signals(self) -> dict[str, FloatArray]:
        """Return the signals by contract name, for :meth:`RecordingWriter.write_block`."""
        out = {n: self.u[i] for i, n in enumerate(INPUT_NAMES)}
        out.update({n: self.y[i] for i, n in enumerate(OUTPUT_NAMES)})
        return out


def mode_snr_db(
    plant: Plant,
    drive: str,
    excitation_rms: float,
    band_hz: tuple[float, float] = (0.01, 5.0),
    *,
    seed: int = 0,
    noise_s: float = 600.0,
) -> FloatArray:
    """Per mode: how far its resonance stands above the noise in an experiment, dB.

    For mode ``i`` at ``f_i``: the excitation PSD times the squared single-mode response
    ``|c_i b_i| / (2 zeta_i w_i^2)`` (mass-normalised modal coordinates), over the PSD
    at ``f_i`` of an unexcited run (ground motion and LVDT noise, Welch), the best output.
    A mode more than 10 dB above the noise counts as excited (as in the shared bench).

    Returns
    -------
    (15,) array
    """
    j = INPUT_NAMES.index(drive)
    fs = plant.sample_rate_hz
    sos = sig.butter(4, band_hz, btype="bandpass", fs=fs, output="sos")
    ff = np.linspace(1e-4, fs / 2, 100_000)
    _, hb = sig.sosfreqz(sos, worN=ff, fs=fs)
    s_white = excitation_rms**2 / np.trapezoid(np.abs(hb) ** 2, ff)
    quiet = simulate_experiment(plant, drive, noise_s, seed=seed, excitation_rms=0.0, warmup_s=50)
    f_n, p_n = sig.welch(quiet.y, fs=fs, nperseg=min(quiet.y.shape[1], 8192), axis=1)
    _, Phi = la.eigh(plant.K, plant.M)
    nd = plant.M.shape[0]
    force = plant.M @ plant.B_c[nd:, j]  # generalized force per unit drive
    out = np.empty(len(plant.modes))
    for i, m in enumerate(plant.modes):
        w = 2 * math.pi * m.frequency_hz
        _, hu = sig.sosfreqz(sos, worN=[m.frequency_hz], fs=fs)
        su = s_white * abs(hu[0]) ** 2
        c = plant.C_y[:, :nd] @ Phi[:, i]
        b = Phi[:, i] @ force
        h = np.abs(c * b) / (2 * m.damping_ratio * w * w)
        noise = np.array([np.interp(m.frequency_hz, f_n, p_n[k]) for k in range(3)])
        out[i] = 10 * np.log10(np.max(su * h**2 / noise))
    return out


def _plant_truth(plant: Plant) -> dict[str, Any]:
    return {
        "seed": plant.seed,
        "sample_rate_hz": plant.sample_rate_hz,
        "n_states": plant.n_states,
        "inputs": list(INPUT_NAMES),
        "outputs": list(OUTPUT_NAMES),
        "modes": plant.mode_table(),
    }


def _n_samples(duration_s: float, fs: float) -> int:
    n = round(float(duration_s) * fs)
    if n < 2:
        raise RecordingError(f"duration_s must cover at least two samples, got {duration_s}")
    return n


def simulate_experiment(
    plant: Plant,
    drive: str = "xCorr",
    duration_s: float = 1800.0,
    *,
    seed: int = 0,
    excitation_rms: float | None = None,
    band_hz: tuple[float, float] = (0.01, 5.0),
    warmup_s: float = 200.0,
    t0_ns: int = DEMO_T0_NS,
    with_snr: bool = False,
) -> Simulation:
    """Simulate one of the paper's open-loop experiments.

    Band-limited white noise (4th-order Butterworth band-pass ``band_hz``) on one virtual
    drive, the other two at zero; ground motion and LVDT noise throughout.

    Parameters
    ----------
    plant : Plant
    drive : {"xCorr", "zCorr", "tyCorr"}
    duration_s : float
        Length of the record, s (1800 s in the paper).
    seed : int
    excitation_rms : float, optional
        RMS of the drive (N or N m); by default 0.1 N and 0.03 N m.
    band_hz : (float, float)
    warmup_s : float
        Simulated and dropped first, so the record starts in steady state.
    t0_ns : int
        Time of the first sample.
    with_snr : bool
        Put each mode's :func:`mode_snr_db` and ``excited`` flag in the truth.

    Returns
    -------
    Simulation
    """
    if drive not in INPUT_NAMES:
        raise RecordingError(f"drive must be one of {', '.join(INPUT_NAMES)}, got {drive!r}")
    fs = plant.sample_rate_hz
    n = _n_samples(duration_s, fs)
    warm = round(warmup_s * fs)
    rng = np.random.default_rng(seed)
    j = INPUT_NAMES.index(drive)
    level = excitation_rms if excitation_rms is not None else (0.03 if j == 2 else 0.1)
    u = np.zeros((3, n + warm))
    u[j] = level * _excitation(rng, n + warm, fs, band_hz)
    g = _ground(rng, n + warm, plant)
    x, _ = _run(plant.A_d, _mm(plant.B_d, u) + _mm(plant.G_d, g), np.zeros(plant.n_states))
    y = _mm(plant.C_y, x) - _mm(plant.S_g, g)
    y += plant.lvdt_noise[:, None] * rng.standard_normal(y.shape)
    snr = mode_snr_db(plant, drive, level, band_hz, seed=seed + 7919) if with_snr else None
    truth = {
        "kind": "experiment",
        "excitation": drive,
        "mode_snr_db": None if snr is None else [float(v) for v in snr],
        "excited": None if snr is None else [bool(v >= 10.0) for v in snr],
        "excitation_rms": level,
        "band_hz": list(band_hz),
        "seed": seed,
        "duration_s": n / fs,
        "plant": _plant_truth(plant),
    }
    return Simulation(u[:, warm:], y[:, warm:], fs, t0_ns, truth, excitation=drive)


def simulate_ambient(
    plant: Plant,
    duration_s: float = 7200.0,
    *,
    scenario: Scenario | str = "stationary",
    seed: int = 0,
    excitation_rms: float = 0.0,
    segment_s: float = 30.0,
    warmup_s: float = 200.0,
    t0_ns: int = DEMO_T0_NS,
) -> Simulation:
    """Simulate an ambient monitoring session, stationary or with a scenario.

    The time-varying plant is rebuilt and re-discretised every ``segment_s`` (piecewise
    constant, exact within each piece; the state is carried across), so the truth's mode
    table at each segment is the plant that produced those samples.

    Parameters
    ----------
    plant : Plant
        The plant at the session's start (its seed and parameters are reused).
    duration_s : float
    scenario : Scenario or str
    seed : int
    excitation_rms : float
        Optional low-level white calibration drive on all three virtual drives (N, N m),
        so that measured transfer functions exist; 0 for pure ambient.
    segment_s : float
        Length of the piecewise-constant pieces of a time-varying plant, s.

    Returns
    -------
    Simulation
        Its truth has the scenario, its timeline (events) and ``tracks``: every segment's
        start time and mode frequencies and damping ratios.
    """
    sc = Scenario(scenario) if isinstance(scenario, str) else scenario
    fs = plant.sample_rate_hz
    n = _n_samples(duration_s, fs)
    warm = round(warmup_s * fs)
    rng = np.random.default_rng(seed)
    total = n + warm
    u = np.zeros((3, total))
    if excitation_rms > 0:
        for j in range(3):
            u[j] = (
                excitation_rms * (0.3 if j == 2 else 1.0) * _excitation(rng, total, fs, (0.01, 5.0))
            )
    g = _ground(rng, total, plant)
    t_s = (np.arange(total) - warm) / fs
    varying = sc.name in ("temperature_drift", "damping_change", "frequency_step")
    seg = max(1, round(segment_s * fs)) if varying else total
    x = np.zeros(plant.n_states)
    y = np.empty((3, total))
    tracks: list[dict[str, Any]] = []
    current = plant
    last_level = -1.0
    ip_modes = [m.index for m in plant.modes if m.name.startswith("IP-")]
    if sc.name == "frequency_step" and not 0 <= sc.mode < len(plant.modes):
        raise RecordingError(
            f"scenario mode {sc.mode} is not one of the plant's {len(plant.modes)}"
        )
    if sc.step_mode is not None and not 0 <= sc.step_mode < len(plant.modes):
        raise RecordingError(
            f"scenario step_mode {sc.step_mode} is not one of the plant's {len(plant.modes)}"
        )
    last_step = False
    for a in range(0, total, seg):
        b = min(total, a + seg)
        if varying:
            lev = float(sc.level(np.array([max(t_s[a], 0.0)]))[0])
            step_on = sc.step_mode is not None and sc.step_start_s <= t_s[a] < sc.step_stop_s
            changed = lev != last_level or step_on != last_step
            last_step = step_on
            if changed:
                if sc.name == "temperature_drift":
                    extra = np.ones(len(plant.modes))
                    if step_on and sc.step_mode is not None:
                        extra[sc.step_mode] = sc.step_factor
                    current = superattenuator_plant(
                        plant.seed,
                        sample_rate_hz=fs,
                        params=plant.params,
                        ip_temperature_k=plant.ip_temperature_k + lev * sc.temperature_k,
                        frequency_scale=extra,
                    )
                elif sc.name == "frequency_step":
                    fscale = np.ones(len(plant.modes))
                    fscale[sc.mode] = 1.0 + lev * (sc.frequency_factor - 1.0)
                    current = superattenuator_plant(
                        plant.seed,
                        sample_rate_hz=fs,
                        params=plant.params,
                        ip_temperature_k=plant.ip_temperature_k,
                        frequency_scale=fscale,
                    )
                else:
                    scale = np.ones(len(plant.modes))
                    scale[ip_modes] = 1.0 + lev * (sc.damping_factor - 1.0)
                    current = superattenuator_plant(
                        plant.seed,
                        sample_rate_hz=fs,
                        params=plant.params,
                        ip_temperature_k=plant.ip_temperature_k,
                        damping_scale=scale,
                    )
                last_level = lev
        else:
            changed = a == 0
        if (t_s[a] >= 0 or b > warm) and (not tracks or changed):
            tracks.append(
                {
                    "t_s": max(0.0, float(t_s[a])),
                    "frequency_hz": [m.frequency_hz for m in current.modes],
                    "damping_ratio": [m.damping_ratio for m in current.modes],
                }
            )
        xs, x = _run(current.A_d, _mm(current.B_d, u[:, a:b]) + _mm(current.G_d, g[:, a:b]), x)
        y[:, a:b] = _mm(current.C_y, xs) - _mm(current.S_g, g[:, a:b])
    y += plant.lvdt_noise[:, None] * rng.standard_normal(y.shape)
    ch = OUTPUT_NAMES.index(sc.channel)
    timeline: list[dict[str, Any]] = []
    if sc.name == "sensor_gain_step":
        step = t_s >= sc.start_s
        y[ch, step] *= sc.gain_factor
        timeline.append({"t_s": sc.start_s, "event": f"{sc.channel} gain x{sc.gain_factor:g}"})
    elif sc.name == "dead_sensor":
        dead = t_s >= sc.start_s
        y[ch, dead] = plant.lvdt_noise[ch] * rng.standard_normal(int(dead.sum()))
        timeline.append({"t_s": sc.start_s, "event": f"{sc.channel} dead (reads noise)"})
    elif sc.name == "temperature_drift":
        timeline += [
            {"t_s": sc.start_s, "event": f"IP temperature starts rising by {sc.temperature_k} K"},
            {"t_s": sc.start_s + sc.ramp_s, "event": "IP temperature settled"},
        ]
        if sc.step_mode is not None:
            name = plant.modes[sc.step_mode].name
            timeline.append(
                {"t_s": sc.step_start_s, "event": f"{name} frequency x{sc.step_factor:g}"}
            )
            if math.isfinite(sc.step_stop_s):
                timeline.append({"t_s": sc.step_stop_s, "event": f"{name} frequency back"})
    elif sc.name == "frequency_step":
        timeline += [
            {
                "t_s": sc.start_s,
                "event": f"mode {sc.mode} frequency starts changing x{sc.frequency_factor:g}",
            },
            {"t_s": sc.start_s + sc.ramp_s, "event": "mode frequency settled"},
        ]
    elif sc.name == "damping_change":
        timeline += [
            {"t_s": sc.start_s, "event": f"IP damping starts changing x{sc.damping_factor:g}"},
            {"t_s": sc.start_s + sc.ramp_s, "event": "IP damping settled"},
        ]
    truth = {
        "kind": "ambient",
        "excitation": "none" if excitation_rms <= 0 else "calibration",
        "excitation_rms": excitation_rms,
        "seed": seed,
        "duration_s": n / fs,
        "scenario": {
            "name": sc.name,
            "start_s": sc.start_s,
            "ramp_s": sc.ramp_s,
            "temperature_k": sc.temperature_k,
            "damping_factor": sc.damping_factor,
            "gain_factor": sc.gain_factor,
            "channel": sc.channel,
            "mode": sc.mode,
            "frequency_factor": sc.frequency_factor,
            "step_mode": sc.step_mode,
            "step_start_s": sc.step_start_s,
            "step_stop_s": sc.step_stop_s if math.isfinite(sc.step_stop_s) else None,
            "step_factor": sc.step_factor,
        },
        "timeline": timeline,
        "tracks": tracks,
        "plant": _plant_truth(plant),
    }
    return Simulation(u[:, warm:], y[:, warm:], fs, t0_ns, truth, excitation="none")


# --------------------------------------------------------------------------- files
def write_simulation(
    sim: Simulation,
    path: str | Path,
    *,
    suspension: str = "WE",
    description: str = "",
    chunk_duration_s: float = 1.0,
) -> tuple[Path, Path]:
    """Write a simulation as a recording plus its truth beside it (``NAME.truth.json``).

    Returns
    -------
    (recording path, truth path)
    """
    p = Path(path)
    truth_path = p.with_name(p.stem + ".truth.json")
    meta = {"excitation": sim.excitation, "description": description or "simulated"}
    with RecordingWriter(
        p,
        suspension=suspension,
        sample_rate_hz=sim.sample_rate_hz,
        metadata=meta,
        chunk_duration_s=chunk_duration_s,
    ) as w:
        w.write_block(sim.t0_ns, sim.signals())
    truth = {**sim.truth, "suspension": suspension, "recording": p.name}
    truth_path.write_text(json.dumps(truth, indent=1) + "\n")
    return p, truth_path


@dataclass(frozen=True)
class DemoSet:
    """The demo files: three excitation recordings, one ambient session, their truth."""

    experiments: dict[str, Path]
    ambient: Path
    truth: dict[str, Path]
    plant_truth: Path

    def all_recordings(self) -> list[Path]:
        """Return every recording path."""
        return [*self.experiments.values(), self.ambient]


def write_demo(
    out_dir: str | Path,
    *,
    seed: int = 0,
    experiment_s: float = 1800.0,
    ambient_s: float = 7200.0,
    suspension: str = "WE",
    progress: Callable[[float], None] | None = None,
    drift_k: float = 3.0,
    drift_ramp_s: float = 2400.0,
    drift_start_s: float = 900.0,
    step_mode: int | None = None,
    step_start_s: float = 0.0,
    step_stop_s: float = math.inf,
    step_factor: float = 1.0,
    parts: str = "all",
) -> DemoSet:
    """Write the demo set: the paper's three 1800 s experiments and a drifting ambient session.

    Files: ``WE_exc_xCorr.mcap``, ``WE_exc_zCorr.mcap``, ``WE_exc_tyCorr.mcap`` and
    ``WE_ambient_temperature_drift.mcap``, each with ``.truth.json`` beside it, and
    ``WE_plant.truth.json`` (the plant's analytic modes).

    Parameters
    ----------
    out_dir : str or Path
        Created if needed.
    seed : int
    experiment_s, ambient_s : float
        Lengths, s.
    suspension : str
    progress : callable, optional
        Called with the fraction done (0..1) after each file.
    drift_k, drift_ramp_s, drift_start_s : float
        The ambient session's IP temperature rise (K), its duration (s, capped at a
        third of the session) and its start (s, capped at an eighth of the session).
    step_mode, step_start_s, step_stop_s, step_factor
        An optional extra frequency step of one plant mode in the ambient session
        (:class:`Scenario`).
    parts : {"all", "experiments", "ambient"}
        Write only the excitations or only the ambient session (the same files as
        ``"all"``, so two processes can write them side by side); the returned paths of
        the part not written are where ``"all"`` puts them.
    """
    if parts not in ("all", "experiments", "ambient"):
        raise RecordingError(f"parts must be all, experiments or ambient, not {parts!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plant = superattenuator_plant(seed)
    experiments: dict[str, Path] = {}
    truth: dict[str, Path] = {}
    t0 = DEMO_T0_NS
    for j, drive in enumerate(INPUT_NAMES):
        if parts == "ambient":
            experiments[drive] = out / f"{suspension}_exc_{drive}.mcap"
            t0 += round((experiment_s + 600) * 1e9)
            continue
        sim = simulate_experiment(
            plant, drive, experiment_s, seed=seed * 100 + 1 + j, t0_ns=t0, with_snr=True
        )
        rec, tr = write_simulation(
            sim,
            out / f"{suspension}_exc_{drive}.mcap",
            suspension=suspension,
            description=f"open-loop excitation of {drive}, band-limited white noise",
            chunk_duration_s=10.0,
        )
        experiments[drive] = rec
        truth[rec.name] = tr
        t0 += round((experiment_s + 600) * 1e9)
        if progress is not None:
            progress((j + 1) * experiment_s / (3 * experiment_s + ambient_s))
    plant_path = out / f"{suspension}_plant.truth.json"
    if parts == "experiments":
        amb_path = out / f"{suspension}_ambient_temperature_drift.mcap"
        return DemoSet(experiments, amb_path, truth, plant_path)
    sim = simulate_ambient(
        plant,
        ambient_s,
        scenario=Scenario(
            "temperature_drift",
            start_s=min(drift_start_s, ambient_s / 8),
            ramp_s=min(drift_ramp_s, ambient_s / 3),
            temperature_k=drift_k,
            step_mode=step_mode,
            step_start_s=step_start_s,
            step_stop_s=step_stop_s,
            step_factor=step_factor,
        ),
        seed=seed * 100 + 10,
        excitation_rms=0.02,
        t0_ns=t0,
    )
    amb, tr = write_simulation(
        sim,
        out / f"{suspension}_ambient_temperature_drift.mcap",
        suspension=suspension,
        description="ambient monitoring, IP temperature drift",
        chunk_duration_s=10.0,
    )
    truth[amb.name] = tr
    plant_path.write_text(json.dumps(_plant_truth(plant), indent=1) + "\n")
    if progress is not None:
        progress(1.0)
    return DemoSet(experiments, amb, truth, plant_path)
