"""The IP's damping loops in operation: diagonal SISO velocity damping on the LVDTs.

Each virtual degree of freedom d (x, z, ty) is closed on its own: the correction sent to
the coils is ``-k_d D(s) y_d``, ``D(s) = w_c s / (s + w_c)`` a derivative band-limited at
``corner_hz`` (a velocity from the LVDT, rolled off before the readout noise dominates),
discretised with the bilinear transform at the plant's rate (Franklin, Powell & Workman,
Digital Control of Dynamic Systems, 3rd ed., 1998, sec. 6.3.1, p. 191). The LVDT noise
goes round the loop with the readout; the recorded ``xCorr``, ``zCorr``, ``tyCorr`` are
the corrections (plus any calibration drive injected at the same summing point).

:func:`damping_loops` chooses the gains so that the closed-loop IP modes reach a quality
factor (7 in x and z, 9 in yaw by default, from about 11-30 open); the closed loop is
written as one discrete system over ``[plant state, controller state]`` so the modal
simulation runs it as it runs the open plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as la
import scipy.signal as sig
from scipy.optimize import linear_sum_assignment

from observer import FloatArray

from ..errors import RecordingError
from .plant import Plant

__all__ = ["DampingLoops", "closed_loop_modes", "damping_loops"]


_DOFS = ("x", "z", "ty")


@dataclass(frozen=True)
class DampingLoops:
    """Three SISO velocity-damping loops, xLvdt -> xCorr, zLvdt -> zCorr, tyLvdt -> tyCorr.

    Attributes
    ----------
    gains : (3,) tuple of float
        ``k_d``: N s/m for x and z, N m s/rad for ty (force per unit LVDT velocity).
    corner_hz : float
        Corner of the band-limited derivative, Hz.
    sample_rate_hz : float
        Rate of the discrete controller, Hz.
    """

    gains: tuple[float, float, float]
    corner_hz: float = 1.0
    sample_rate_hz: float = 50.0

    def __post_init__(self) -> None:
        if len(self.gains) != 3 or not all(math.isfinite(g) and g >= 0 for g in self.gains):
            raise RecordingError(f"loop gains must be three finite values >= 0, got {self.gains}")
        if not 0 < self.corner_hz < self.sample_rate_hz / 2:
            raise RecordingError(
                f"corner_hz must lie in (0, {self.sample_rate_hz / 2:g}) Hz, got {self.corner_hz}"
            )

    def transfer_functions(self) -> list[tuple[FloatArray, FloatArray]]:
        """Return each loop's discrete ``(b, a)`` from LVDT to correction (the minus included)."""
        wc = 2 * math.pi * self.corner_hz
        b, a = sig.bilinear([wc, 0.0], [1.0, wc], fs=self.sample_rate_hz)
        b, a = np.asarray(b, dtype=np.float64), np.asarray(a, dtype=np.float64)
        return [(-k * b, a.copy()) for k in self.gains]

    def state_space(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Return the controller ``(A_k, B_k, C_k, D_k)``: LVDTs (3) to corrections (3)."""
        # first order, controllable form: (b0 + b1 q^-1) / (1 + a1 q^-1), a0 = 1
        tfs = self.transfer_functions()
        a1 = np.array([a[1] / a[0] for _, a in tfs])
        b0 = np.array([b[0] / a[0] for b, a in tfs])
        b1 = np.array([b[1] / a[0] for b, a in tfs])
        return np.diag(-a1), np.eye(3), np.diag(b1 - b0 * a1), np.diag(b0)

    def truth(self) -> dict[str, Any]:
        """Return the loops as JSON-ready values."""
        return {
            "kind": "velocity_damping",
            "gains": list(self.gains),
            "corner_hz": self.corner_hz,
            "sample_rate_hz": self.sample_rate_hz,
            "filters": [{"b": b.tolist(), "a": a.tolist()} for b, a in self.transfer_functions()],
        }


def closed_loop_system(
    plant: Plant, loops: DampingLoops, readout_gain: FloatArray | None = None
) -> tuple[FloatArray, FloatArray]:
    """Return the discrete closed loop over ``[x, x_k]`` driven by ``[r, ground, noise]``.

    With the measured readout ``y_m = G (C_y x - S_g g) + n`` (``G`` the diagonal
    ``readout_gain``, 0 for a dead LVDT) and the drive ``u = C_k x_k + D_k y_m + r``::

        x[k+1]   = A_d x + B_d u + G_d g
        x_k[k+1] = A_k x_k + B_k y_m

    Returns
    -------
    A_cl : (n + 3, n + 3) array
    B_cl : (n + 3, 9) array
        Columns: calibration drive r (3), ground g (3), readout noise n (3).
    """
    if abs(loops.sample_rate_hz - plant.sample_rate_hz) > 1e-9 * plant.sample_rate_hz:
        raise RecordingError(
            f"the loops run at {loops.sample_rate_hz:g} Hz, the plant at {plant.sample_rate_hz:g}"
        )
    A_k, B_k, C_k, D_k = loops.state_space()
    G = np.diag(np.ones(3) if readout_gain is None else readout_gain)
    Cm, Sm = G @ plant.C_y, G @ plant.S_g
    B, n, nk = plant.B_d, plant.n_states, A_k.shape[0]
    A_cl = np.block([[plant.A_d + B @ D_k @ Cm, B @ C_k], [B_k @ Cm, A_k]])
    B_cl = np.block(
        [
            [B, plant.G_d - B @ D_k @ Sm, B @ D_k],
            [np.zeros((nk, 3)), -B_k @ Sm, B_k],
        ]
    )
    assert A_cl.shape == (n + nk, n + nk)  # internal: shapes follow from the plant
    return A_cl, B_cl


def closed_loop_modes(plant: Plant, loops: DampingLoops) -> list[tuple[float, float]]:
    """Each plant mode as operated: ``(frequency_hz, damping_ratio)`` of its closed-loop pole.

    The closed-loop poles (``s = ln z / dt``) are matched one to one to the plant's
    open-loop poles by the distance ``|ln(s_cl / s_ol)|`` (Hungarian assignment); the
    controller's real poles take no part.

    Returns
    -------
    list of (float, float)
        In the plant's mode order.
    """
    A_cl, _ = closed_loop_system(plant, loops)
    z = la.eigvals(A_cl)
    if np.max(np.abs(z)) >= 1.0:
        raise RecordingError(f"the damping loops with gains {loops.gains} are unstable")
    s = np.log(z.astype(np.complex128)) * plant.sample_rate_hz
    s = s[s.imag > 1e-9]
    s_ol = plant.poles_continuous()[::2]  # one of each pair: +imaginary part
    cost = np.abs(np.log(s[:, None] / s_ol[None, :]))
    r, c = linear_sum_assignment(cost)
    out = [(math.nan, math.nan)] * len(plant.modes)
    for i, j in zip(r, c, strict=True):
        out[j] = (float(abs(s[i]) / (2 * math.pi)), float(-s[i].real / abs(s[i])))
    return out


def damping_loops(
    plant: Plant,
    *,
    target_q: float | tuple[float, float, float] = (7.0, 7.0, 9.0),
    corner_hz: float = 1.0,
    tolerance: float = 1e-2,
) -> DampingLoops:
    """Design the loops' gains so that the plant's IP modes reach their target Q.

    Gain ``k_d`` of dof ``d`` acts mostly on the IP mode ``IP-d``; the added damping is
    nearly proportional to the gain, so each gain is rescaled by the damping still missing
    over the damping it added, on the exact closed-loop poles, until every IP mode's Q is
    within ``tolerance`` (relative) of its target.

    Parameters
    ----------
    plant : Plant
    target_q : float or (3,) tuple of float
        Closed-loop quality factors ``1 / (2 zeta)`` of IP-x, IP-z, IP-ty, each below the
        mode's open-loop Q (the loops add damping). Yaw's default is gentler: a damper on
        the top ring's yaw cannot damp the IP yaw mode (the whole chain turning) much
        below Q 7 on every member of the family, and gains near that limit clamp the ring
        and move the chain's torsion modes.
    corner_hz : float
    tolerance : float

    Returns
    -------
    DampingLoops
    """
    targets = np.broadcast_to(np.asarray(target_q, dtype=np.float64), (3,))
    ip = {m.dof: m for m in plant.modes if m.name.startswith("IP-")}
    zeta_t = 1.0 / (2.0 * targets)
    if set(ip) != set(_DOFS) or any(ip[d].damping_ratio >= zeta_t[i] for i, d in enumerate(_DOFS)):
        raise RecordingError(
            f"target_q {tuple(targets.tolist())} must lie below the IP modes' open-loop Q "
            f"({', '.join(f'{m.name} {1 / (2 * m.damping_ratio):.1f}' for m in ip.values())})"
        )

    def ip_zeta(gains: FloatArray) -> FloatArray:
        loops = DampingLoops(
            (float(gains[0]), float(gains[1]), float(gains[2])), corner_hz, plant.sample_rate_hz
        )
        cl = closed_loop_modes(plant, loops)
        return np.array([cl[ip[d].index][1] for d in _DOFS])

    # Levenberg-Marquardt on the log-gains, the Jacobian by finite differences, with
    # backtracking: the IP x and z modes can lie along any horizontal axis (the legs'
    # anisotropy), so both gains act on both, nearly alike at 45 degrees (J nearly singular)
    log_g = np.log([10.0, 10.0, 1.0])  # N s/m, N s/m, N m s/rad: small, to start
    zeta = ip_zeta(np.exp(log_g))
    for _ in range(30):
        err = zeta / zeta_t - 1.0
        if np.all(np.abs(err) < tolerance):
            g = np.exp(log_g)
            return DampingLoops(
                (float(g[0]), float(g[1]), float(g[2])), corner_hz, plant.sample_rate_hz
            )
        J = np.empty((3, 3))  # d (zeta / zeta_t) / d ln(gain)
        for k in range(3):
            bumped = log_g.copy()
            bumped[k] += 0.01
            J[:, k] = (ip_zeta(np.exp(bumped)) / zeta_t - 1.0 - err) / 0.01
        JtJ = J.T @ J
        step = np.linalg.solve(JtJ + 1e-4 * np.trace(JtJ) * np.eye(3), -J.T @ err)
        step = np.clip(step, -1.0, 1.0)
        for _halving in range(8):
            trial = ip_zeta(np.exp(log_g + step))
            if np.linalg.norm(trial / zeta_t - 1.0) < np.linalg.norm(err):
                break
            step = step / 2
        log_g, zeta = log_g + step, trial
    raise RecordingError(f"could not reach Q = {tuple(targets.tolist())} on the IP modes")
