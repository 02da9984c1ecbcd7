"""The superattenuator plant: state space, analytic modes, zero-order hold at 50 Hz.

The matrices come from :mod:`.mechanics`; this module puts them in first-order form over
``[q, dq/dt]`` with the virtual drives, the ground (entering through the IP legs' base,
which the LVDTs, reading ring minus ground, also see directly) and the virtual readouts,
and discretises them with the zero-order hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
import scipy.linalg as la
from numpy.typing import ArrayLike, NDArray

from observer import FloatArray, StateSpaceModel

from ..errors import RecordingError
from .family import FREQUENCY_SPREAD, family_parameters
from .mechanics import G_MS2, N_STAGES, PlantParameters, build_mechanics, modes_and_damping

__all__ = [
    "ACC_NAMES",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "Plant",
    "PlantMode",
    "superattenuator_plant",
]


INPUT_NAMES: Final = ("xCorr", "zCorr", "tyCorr")
OUTPUT_NAMES: Final = ("xLvdt", "zLvdt", "tyLvdt")
ACC_NAMES: Final = ("xAcc", "zAcc", "tyAcc")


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
    C_acc, D_acc, G_acc : (3, 30), (3, 3), (3, 3) arrays
        State, virtual drive and ground to the virtual accelerometer readouts
        (m/s^2, m/s^2, rad/s^2), tilt coupling included.
    acc_noise_asd : (3,) array
        The accelerometers' white noise floor, per sqrt(Hz); it rises as ``1/f`` below
        ``params.acc_noise_corner_hz``.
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
    C_acc: FloatArray
    D_acc: FloatArray
    G_acc: FloatArray
    acc_noise_asd: FloatArray
    ip_temperature_k: float = 0.0
    variation: float = 0.0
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

    def accelerometer_state_space(self) -> StateSpaceModel:
        """Return the discrete plant from the virtual drives to the accelerometers."""
        return StateSpaceModel(
            A=self.A_d,
            B=self.B_d,
            C=self.C_acc,
            D=self.D_acc,
            dt_s=self.dt_s,
            input_names=INPUT_NAMES,
            output_names=ACC_NAMES,
            name="superattenuator plant, accelerometers (truth)",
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

    def rebuilt(
        self,
        *,
        ip_temperature_k: float | None = None,
        damping_scale: ArrayLike | None = None,
        frequency_scale: ArrayLike | None = None,
    ) -> Plant:
        """Return this plant (same seed, parameters and rate) changed as a scenario says.

        Parameters
        ----------
        ip_temperature_k : float, optional
            The IP flex joints' temperature offset, K (default: this plant's).
        damping_scale, frequency_scale : (15,) sequence, optional
            As in :func:`superattenuator_plant`.
        """
        return superattenuator_plant(
            self.seed,
            sample_rate_hz=self.sample_rate_hz,
            params=self.params,
            ip_temperature_k=self.ip_temperature_k
            if ip_temperature_k is None
            else ip_temperature_k,
            damping_scale=damping_scale,
            frequency_scale=frequency_scale,
        )


def _zoh(A: FloatArray, B: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A
    big[:n, n:] = B
    E = la.expm(big * dt)
    return E[:n, :n], E[:n, n:]


def _scaled_stiffness(M: FloatArray, K: FloatArray, frequency_scale: ArrayLike) -> FloatArray:
    """``M Phi diag(s^2 w^2) Phi^T M``: each mode's frequency times ``s``, shapes kept."""
    fsc = np.asarray(frequency_scale, dtype=np.float64)
    w2_0, Phi_0 = la.eigh(K, M)
    if fsc.shape != w2_0.shape or not np.all(fsc > 0):
        raise RecordingError(
            f"frequency_scale has shape {fsc.shape}, expected {w2_0.shape} positive factors"
        )
    MP = M @ Phi_0
    K = MP @ np.diag(w2_0 * fsc**2) @ MP.T
    return np.asarray(0.5 * (K + K.T), dtype=np.float64)


def _mode_names(groups: list[str]) -> list[str]:
    names: list[str] = []
    counts: dict[str, int] = {}
    for g in groups:
        k = counts.get(g, 0)
        counts[g] = k + 1
        names.append(f"IP-{g}" if k == 0 else f"chain-{g}{k}")
    return names


def superattenuator_plant(
    seed: int = 0,
    *,
    sample_rate_hz: float = 50.0,
    params: PlantParameters | None = None,
    ip_temperature_k: float = 0.0,
    damping_scale: ArrayLike | None = None,
    frequency_scale: ArrayLike | None = None,
    variation: float = 0.0,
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
    variation : float
        0 (the default) is the nominal plant of ``seed``, the demo's and the benches';
        1 draws the seed's member of the plant family (:mod:`.family`: mode frequencies
        within +-15 % of nominal, damping, couplings and calibration errors varied);
        values between shrink the spread.

    Returns
    -------
    Plant
    """
    pr = params or PlantParameters()
    fs = float(sample_rate_hz)
    if not fs > 0:
        raise RecordingError(f"sample_rate_hz must be positive, got {sample_rate_hz}")
    if not 0.0 <= variation <= 1.0:
        raise RecordingError(f"variation must lie in [0, 1], got {variation}")
    if variation > 0:
        pr = _family_member(seed, fs, pr, variation)
    return _assemble(
        seed, fs, pr, ip_temperature_k, damping_scale, frequency_scale, float(variation)
    )


def _family_member(
    seed: int, fs: float, base: PlantParameters, variation: float
) -> PlantParameters:
    """Draw the seed's member, redrawing any whose modes leave the frequency spread."""
    f_nom = np.array([m.frequency_hz for m in _assemble(seed, fs, base).modes])
    rng = np.random.default_rng((seed, 0xFA11))
    for _ in range(100):
        pr = family_parameters(base, rng, variation)
        try:
            f = np.array([m.frequency_hz for m in _assemble(seed, fs, pr).modes])
        except RecordingError:  # an unstable draw of the IP: draw again
            continue
        if np.all(np.abs(f / f_nom - 1.0) <= FREQUENCY_SPREAD):
            return pr
    raise RecordingError(f"no member of the plant family within the spread for seed {seed}")


def _assemble(
    seed: int,
    fs: float,
    pr: PlantParameters,
    ip_temperature_k: float = 0.0,
    damping_scale: ArrayLike | None = None,
    frequency_scale: ArrayLike | None = None,
    variation: float = 0.0,
) -> Plant:
    """Build the plant from its parameters (validated by the caller)."""
    b = build_mechanics(pr, seed, ip_temperature_k)
    M, K = b.M, b.K
    if frequency_scale is not None:
        K = _scaled_stiffness(M, K, frequency_scale)
    scale = None if damping_scale is None else np.asarray(damping_scale, dtype=np.float64)
    w, zeta, C, groups, part = modes_and_damping(M, K, pr, scale)
    nd = M.shape[0]
    Minv = np.linalg.inv(M)
    A_c = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-Minv @ K, -Minv @ C]])
    F_u = np.zeros((nd, 3))
    F_u[b.top, :] = b.drive
    F_g = np.zeros((nd, 3))
    F_g[b.top, :] = b.K_ip_net  # the legs' base moves with the ground
    B_c = np.vstack([np.zeros((nd, 3)), Minv @ F_u])
    G_c = np.vstack([np.zeros((nd, 3)), Minv @ F_g])
    C_y = np.zeros((3, 2 * nd))
    C_y[:, b.top] = b.readout
    A_d, BG = _zoh(A_c, np.hstack([B_c, G_c]), 1.0 / fs)
    # accelerometers: S_a (q''_top + T (q_top - ground)), T the tilt term g kappa / L
    tilt = np.diag([G_MS2 * pr.ring_tilt_per_leg_tilt / pr.ip_leg_length_m] * 2 + [0.0])
    acc_rows = [nd + i for i in b.top]
    C_acc = A_c[acc_rows, :].copy()
    C_acc[:, b.top] += tilt
    C_acc = b.acc_readout @ C_acc
    D_acc = b.acc_readout @ B_c[acc_rows, :]
    G_acc = b.acc_readout @ (G_c[acc_rows, :] - tilt)
    names = _mode_names(groups)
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
    return Plant(
        params=pr,
        seed=seed,
        dof_names=tuple(f"{g}{j}" for g in ("x", "z", "ty") for j in range(N_STAGES)),
        M=M,
        K=K,
        C=C,
        A_c=A_c,
        B_c=B_c,
        G_c=G_c,
        C_y=C_y,
        S_g=b.readout.copy(),
        sample_rate_hz=fs,
        A_d=A_d,
        B_d=BG[:, :3],
        G_d=BG[:, 3:],
        modes=modes,
        lvdt_noise=np.array([pr.lvdt_noise_m, pr.lvdt_noise_m, pr.lvdt_noise_rad]),
        C_acc=C_acc,
        D_acc=D_acc,
        G_acc=G_acc,
        acc_noise_asd=np.array(
            [pr.acc_noise_asd_ms2, pr.acc_noise_asd_ms2, pr.acc_noise_asd_rads2]
        ),
        ip_temperature_k=ip_temperature_k,
        variation=variation,
    )
