"""An LQG regulator against another controller on its design model (re-exported by lqg).

The reference is any discrete controller from the model's outputs to its inputs, e.g.
the diagonal SISO velocity loops the suspensions run today. Both loops are closed on the
identified innovation model ``x[k+1] = A x + B u + K e``, ``y = C x + D u + e`` driven by
its own innovations (``cov(e) = noise_covariance``), so the comparison uses nothing but
the model: each mode's closed-loop damping (Hungarian matching of poles, as
:func:`~observer.tune_lqg` reports the regulator's), the disk margin, and the RMS of each
output in a frequency band from the closed-loop spectrum (Parseval on a dense grid:
``sigma^2 = int_band sum_j |T_ij(f)|^2 S_jj(f) df``, one-sided white ``S = 2 dt Sigma``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la

from . import _lqg_loop as loop
from ._lqg_types import ControllerDesignError, LqgController
from .errors import DimensionError
from .types import FloatArray, StateSpaceModel

__all__ = ["LoopComparison", "ModeComparison", "compare_loops"]


@dataclass(frozen=True)
class ModeComparison:
    """One mode: open loop, under the reference controller and under the LQG.

    Attributes
    ----------
    index : int
        Index in the design model's mode table.
    frequency_hz, damping_ratio : float
        Open loop.
    reference_frequency_hz, reference_damping_ratio : float
        Under the reference controller (the model's pole it moved to).
    lqg_frequency_hz, lqg_damping_ratio : float
        Under the LQG regulator (``eig(A - B F)``).
    """

    index: int
    frequency_hz: float
    damping_ratio: float
    reference_frequency_hz: float
    reference_damping_ratio: float
    lqg_frequency_hz: float
    lqg_damping_ratio: float


@dataclass(frozen=True)
class LoopComparison:
    """What :func:`compare_loops` finds.

    Attributes
    ----------
    modes : tuple of ModeComparison
    band_hz : (float, float)
    output_names : tuple of str
    rms_open, rms_reference, rms_lqg : (p,) arrays
        Band RMS of each output (model units) with no loop, the reference, the LQG.
    reference_disk_margin : float
        Disk margin of the reference loop on the model (coils and sensors, the smaller).
    reference_stable : bool
        Whether the reference loop is stable on the model (if not, its figures are NaN).
    """

    modes: tuple[ModeComparison, ...]
    band_hz: tuple[float, float]
    output_names: tuple[str, ...]
    rms_open: FloatArray
    rms_reference: FloatArray
    rms_lqg: FloatArray
    reference_disk_margin: float
    reference_stable: bool


def _innovation_loop(
    md: StateSpaceModel, ctrl: StateSpaceModel | None
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Return ``(A, B, C, D)`` from the innovations ``e`` to the outputs ``y``, loop closed."""
    K: FloatArray = md.K  # type: ignore[assignment]
    p = md.n_outputs
    if ctrl is None:
        return md.A, K, md.C, np.eye(p)
    Bk, Ck, Dk = ctrl.B, ctrl.C, ctrl.D
    E = np.linalg.inv(np.eye(p) - md.D @ Dk)  # y = E (C x + D Ck xk + e)
    Cy = np.hstack([E @ md.C, E @ md.D @ Ck])
    # u = Ck xk + Dk y, so e reaches x through K and through B Dk E, and xk through Bk E
    Acl = loop.feedback_matrix(md, ctrl)
    Bcl = np.vstack([K + md.B @ Dk @ E, Bk @ E])
    return Acl, np.asarray(Bcl, dtype=np.float64), Cy, np.asarray(E, dtype=np.float64)


def _band_rms(
    sys: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    Sigma: FloatArray,
    dt_s: float,
    band_hz: tuple[float, float],
    n_freq: int,
) -> FloatArray:
    A, B, C, D = sys
    f = np.linspace(band_hz[0], band_hz[1], n_freq)
    lam, V = la.eig(A)
    CV, ViB = C @ V, la.solve(V, B)
    zf = np.exp(2j * np.pi * f * dt_s)
    H = np.einsum("ik,fk,kj->fij", CV, 1.0 / (zf[:, None] - lam[None, :]), ViB) + D[None]
    L = la.cholesky(0.5 * (Sigma + Sigma.T) + 1e-300 * np.eye(Sigma.shape[0]), lower=True)
    P = np.sum(np.abs(H @ L) ** 2, axis=2) * 2.0 * dt_s  # (F, p) one-sided PSD
    return np.asarray(np.sqrt(np.trapezoid(P, f, axis=0)), dtype=np.float64)


def _reference_modes(
    lqg: LqgController, reference: StateSpaceModel
) -> tuple[list[tuple[float, float]], float, bool]:
    md = lqg.design_model
    z = np.asarray(la.eigvals(loop.feedback_matrix(md, reference)), dtype=np.complex128)
    if np.abs(z).max() >= 1.0:
        return [(float("nan"), float("nan"))] * len(lqg.modes), float("nan"), False
    dt = md.dt_s
    s_ol = loop.continuous_poles(
        np.array([np.exp(dt * _s(m.frequency_hz, m.damping_ratio)) for m in lqg.modes]), dt
    )
    s_cl = loop.continuous_poles(loop.upper_poles(z), dt)
    out = []
    for j in loop.match_poles(s_ol, s_cl):
        w = abs(s_cl[j])
        out.append((float(w / (2 * np.pi)), float(-s_cl[j].real / w) if w > 0 else 1.0))
    S_in, S_out = loop.sensitivities(md, reference, loop.robustness_grid(dt, z))
    dm = min(loop.disk_margin(S_in)[0], loop.disk_margin(S_out)[0])
    return out, dm, True


def _s(f_hz: float, zeta: float) -> complex:
    w = 2 * np.pi * f_hz
    return complex(-zeta * w, w * np.sqrt(max(1.0 - zeta * zeta, 0.0)))


def compare_loops(
    lqg: LqgController,
    reference: StateSpaceModel,
    *,
    band_hz: tuple[float, float] = (0.05, 0.5),
    n_freq: int = 3000,
) -> LoopComparison:
    """Compare an LQG regulator with a reference controller on the LQG's design model.

    Parameters
    ----------
    lqg : LqgController
        From :func:`~observer.lqg_regulator` or :func:`~observer.tune_lqg`.
    reference : StateSpaceModel
        Discrete controller, the model's outputs (its inputs) to the model's inputs (its
        outputs), positive-feedback convention (``u = K_ref(z) y``, the minus included),
        at the model's rate.
    band_hz : (float, float)
        Band of the RMS, Hz (default the microseism band 0.05-0.5 Hz).
    n_freq : int
        Frequencies of the band's grid.

    Returns
    -------
    LoopComparison

    Raises
    ------
    DimensionError
        A reference whose sizes do not fit the model.
    ControllerDesignError
        A reference at another rate, a model without noise covariance, or a band outside
        (0, Nyquist).
    """
    md = lqg.design_model
    if (reference.n_inputs, reference.n_outputs) != (md.n_outputs, md.n_inputs):
        raise DimensionError(
            f"the reference controller maps {reference.n_inputs} sensors to "
            f"{reference.n_outputs} coils; the model has {md.n_outputs} outputs and "
            f"{md.n_inputs} inputs"
        )
    if not np.isclose(reference.dt_s, md.dt_s, rtol=1e-9):
        raise ControllerDesignError(
            f"the reference controller runs at {reference.sample_rate_hz:g} Hz, the model "
            f"at {md.sample_rate_hz:g} Hz"
        )
    lo, hi = float(band_hz[0]), float(band_hz[1])
    if not 0.0 < lo < hi < 0.5 / md.dt_s:
        raise ControllerDesignError(
            f"band_hz {band_hz} must satisfy 0 < low < high < {0.5 / md.dt_s:g} Hz (Nyquist)"
        )
    if md.noise_covariance is None:
        raise ControllerDesignError(
            "the model has no noise_covariance: the band RMS needs the innovations' covariance"
        )
    Sigma = np.asarray(md.noise_covariance, dtype=np.float64)
    ref_modes, ref_dm, stable = _reference_modes(lqg, reference)
    band = (lo, hi)
    nan = np.full(md.n_outputs, np.nan)
    modes = tuple(
        ModeComparison(
            index=m.index,
            frequency_hz=m.frequency_hz,
            damping_ratio=m.damping_ratio,
            reference_frequency_hz=rf,
            reference_damping_ratio=rz,
            lqg_frequency_hz=m.closed_frequency_hz,
            lqg_damping_ratio=m.closed_damping_ratio,
        )
        for m, (rf, rz) in zip(lqg.modes, ref_modes, strict=True)
    )
    return LoopComparison(
        modes=modes,
        band_hz=band,
        output_names=md.output_names,
        rms_open=_band_rms(_innovation_loop(md, None), Sigma, md.dt_s, band, n_freq),
        rms_reference=(
            _band_rms(_innovation_loop(md, reference), Sigma, md.dt_s, band, n_freq)
            if stable
            else nan
        ),
        rms_lqg=_band_rms(_innovation_loop(md, lqg.controller), Sigma, md.dt_s, band, n_freq),
        reference_disk_margin=ref_dm,
        reference_stable=stable,
    )
