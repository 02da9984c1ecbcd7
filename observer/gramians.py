"""Discrete Lyapunov gramians, Hankel singular values and the observability verdict.

For a stable discrete model ``x[k+1] = A x[k] + B u[k]``, ``y[k] = C x[k] + D u[k]`` the
gramians solve (Zhou, Doyle & Glover 1996, Robust and Optimal Control, sec. 21.1, p. 526)::

    Wc = A Wc A^T + B B^T        (controllability)
    Wo = A^T Wo A + C^T C        (observability)

and the Hankel singular values are ``sqrt(eig(Wc Wo))`` (ibid., sec. 7.3, p. 163). The PBH
test (Hautus 1969; Kailath 1980, Linear Systems, p. 135) names unobservable poles and
decides detectability for models whose gramian does not exist.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la

from . import _validation as check
from .errors import NumericalError
from .types import FloatArray, StateSpaceModel

__all__ = [
    "ObservabilityReport",
    "controllability_gramian",
    "hankel_singular_values",
    "observability",
    "observability_gramian",
    "spectral_radius",
]

#: A pole counts as stable when ``|z| < 1 - STABILITY_MARGIN``.
STABILITY_MARGIN = 1e-10


def spectral_radius(model: StateSpaceModel) -> float:
    """Largest pole magnitude ``max |eig(A)|`` (1.0 or more: not asymptotically stable)."""
    if model.n_states == 0:
        return 0.0
    return float(np.max(np.abs(la.eigvals(model.A))))


def _require_stable(model: StateSpaceModel, what: str) -> None:
    rho = spectral_radius(model)
    if rho >= 1.0 - STABILITY_MARGIN:
        raise NumericalError(
            f"the {what} gramian does not exist: the model is not stable "
            f"(spectral radius {rho:.12g} >= 1); use observability() for a PBH verdict"
        )


def _lyapunov(A: FloatArray, Q: FloatArray, what: str) -> FloatArray:
    """Solve ``X = A X A^T + Q`` and check the residual (the defining equation)."""
    try:
        X = la.solve_discrete_lyapunov(A, Q, method="bilinear" if A.shape[0] > 10 else "direct")
    except (la.LinAlgError, ValueError) as exc:
        raise NumericalError(f"the {what} Lyapunov equation failed: {exc}") from None
    X = 0.5 * (X + X.T)
    scale = max(float(np.abs(X).max()), float(np.abs(Q).max()), 1e-300)
    residual = float(np.abs(A @ X @ A.T + Q - X).max()) / scale
    if not np.isfinite(residual) or residual > 1e-6:
        raise NumericalError(
            f"the {what} Lyapunov equation has a relative residual of {residual:.3g}: "
            "the model is too close to instability for a gramian"
        )
    out = np.asarray(X, dtype=np.float64)
    out.setflags(write=False)
    return out


def controllability_gramian(model: StateSpaceModel) -> FloatArray:
    """Solve for the controllability gramian of a stable model.

    Parameters
    ----------
    model : StateSpaceModel
        A stable discrete model (all poles strictly inside the unit circle).

    Returns
    -------
    Wc : (n, n) array
        Symmetric positive semi-definite solution of ``Wc = A Wc A^T + B B^T``
        (Zhou, Doyle & Glover 1996, p. 526); units of state squared per unit input squared.

    Raises
    ------
    NumericalError
        When the model is not stable (the infinite sum diverges) or the solver fails.
    """
    _require_stable(model, "controllability")
    return _lyapunov(model.A, model.B @ model.B.T, "controllability")


def observability_gramian(model: StateSpaceModel) -> FloatArray:
    """Solve for the observability gramian of a stable model.

    Parameters
    ----------
    model : StateSpaceModel
        A stable discrete model.

    Returns
    -------
    Wo : (n, n) array
        Symmetric positive semi-definite solution of ``Wo = A^T Wo A + C^T C``
        (Zhou, Doyle & Glover 1996, p. 526).

    Raises
    ------
    NumericalError
        When the model is not stable or the solver fails.
    """
    _require_stable(model, "observability")
    return _lyapunov(model.A.T, model.C.T @ model.C, "observability")


def _psd_factor(X: FloatArray) -> FloatArray:
    """``R`` with ``X = R R^T`` for a symmetric PSD ``X`` (negative round-off clipped)."""
    w, U = la.eigh(X)
    return np.asarray(U * np.sqrt(np.clip(w, 0.0, None)), dtype=np.float64)


def hankel_singular_values(model: StateSpaceModel) -> FloatArray:
    """Hankel singular values of a stable model, in descending order.

    Computed as the singular values of ``Ro^T Rc`` with ``Wc = Rc Rc^T``,
    ``Wo = Ro Ro^T`` (the square-root method, Laub et al. 1987, IEEE TAC 32, p. 115),
    which avoids the non-symmetric product ``Wc Wo``.

    Parameters
    ----------
    model : StateSpaceModel
        A stable discrete model.

    Returns
    -------
    hsv : (n,) array
        ``sigma_1 >= ... >= sigma_n >= 0``, invariant under similarity transforms.

    Raises
    ------
    NumericalError
        When the model is not stable.
    """
    if model.n_states == 0:
        return np.zeros(0)
    _require_stable(model, "controllability")
    return _hsv_of_stable(model)


def _hsv_of_stable(model: StateSpaceModel) -> FloatArray:
    """Hankel singular values of a model already known to be stable."""
    if model.n_states == 0:
        return np.zeros(0)
    Rc = _psd_factor(_lyapunov(model.A, model.B @ model.B.T, "controllability"))
    Ro = _psd_factor(_lyapunov(model.A.T, model.C.T @ model.C, "observability"))
    hsv = la.svd(Ro.T @ Rc, compute_uv=False)
    out = np.sort(np.asarray(hsv, dtype=np.float64))[::-1].copy()
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class ObservabilityReport:
    """Verdict on whether the states can be estimated from the outputs.

    Attributes
    ----------
    observable : bool
        Every pole passes the PBH test ``rank [zI - A; C] = n``.
    detectable : bool
        Every pole that fails the PBH test is stable (``|z| < 1``): a Kalman observer exists.
    condition_number : float
        ``lambda_max / lambda_min`` of the observability gramian (of the ``n``-step
        observability gramian when the model is not stable); ``inf`` when singular.
    rank : int
        Numerical rank of that gramian.
    unobservable_poles : tuple of complex
        The poles that fail the PBH test.
    pbh_margins : (n,) array
        For each pole, the smallest singular value of ``[zI - A; C]`` relative to the
        scale of ``[A; C]`` (above order 60: of ``C Q`` with ``Q`` an orthonormal basis of
        the pole's eigenvectors): how far each pole is from unobservable.
    gramian : str
        ``"infinite"`` (the Lyapunov gramian) or ``"finite n-step"``.
    """

    observable: bool
    detectable: bool
    condition_number: float
    rank: int
    unobservable_poles: tuple[complex, ...]
    pbh_margins: FloatArray
    gramian: str


#: Up to this order the PBH margins come from one SVD per pole; above it from the
#: eigenvectors (one eigen-decomposition in all), which is O(n^3) instead of O(n^4).
PBH_SVD_MAX_ORDER = 60


def _pbh_margins(A: FloatArray, C: FloatArray) -> tuple[np.ndarray, FloatArray]:
    """Poles and, per pole, how far ``[zI - A; C]`` is from losing rank (relative)."""
    n = A.shape[0]
    scale = max(float(np.linalg.norm(A, 2)), float(np.linalg.norm(C, 2)), 1e-300)
    if n <= PBH_SVD_MAX_ORDER:
        poles = la.eigvals(A)
        margins = np.empty(n)
        Cc = C.astype(np.complex128)
        for i, z in enumerate(poles):
            M = np.vstack([z * np.eye(n) - A, Cc])
            margins[i] = float(la.svd(M, compute_uv=False)[-1]) / scale
        return poles, margins
    # For a diagonalisable A the PBH rank drops at z exactly when C annihilates a vector
    # of z's eigenspace: margin = sigma_min(C Q) for an orthonormal basis Q of the
    # eigenvectors of the (numerically) repeated pole z.
    poles, V = la.eig(A)
    margins = np.empty(n)
    tol_z = 1e-8 * max(1.0, float(np.abs(poles).max()))
    for i, z in enumerate(poles):
        group = np.flatnonzero(np.abs(poles - z) <= tol_z)
        Q, _ = np.linalg.qr(V[:, group])
        margins[i] = float(la.svd(C @ Q, compute_uv=False).min(initial=np.inf)) / scale
        if group.size > C.shape[0]:
            margins[i] = 0.0  # more independent modes at one pole than outputs
    return poles, margins


def observability(model: StateSpaceModel, *, tol: float = 1e-9) -> ObservabilityReport:
    """Observability and detectability verdict with its condition number.

    Parameters
    ----------
    model : StateSpaceModel
        Any discrete model (stable or not).
    tol : float
        A pole is unobservable when its PBH margin (smallest singular value of
        ``[zI - A; C]`` over ``max(||A||, ||C||)``) is below ``tol``.

    Returns
    -------
    ObservabilityReport

    Notes
    -----
    PBH test: Kailath 1980, Linear Systems, p. 135. For a stable model the condition number
    is that of the infinite observability gramian; otherwise of
    ``sum_{k<n} (A^T)^k C^T C A^k``.

    Raises
    ------
    DimensionError
        When ``tol`` is not a positive number.
    """
    return _observability(model, check.positive_number("tol", tol))


def _observability(model: StateSpaceModel, tol: float) -> ObservabilityReport:
    n = model.n_states
    A, C = model.A, model.C
    if n == 0:
        return ObservabilityReport(True, True, 1.0, 0, (), np.zeros(0), "infinite")
    poles, margins = _pbh_margins(A, C)
    bad = [complex(z) for z, mg in zip(poles, margins, strict=True) if mg < tol]
    detectable = all(abs(z) < 1.0 - STABILITY_MARGIN for z in bad)
    stable = float(np.max(np.abs(poles))) < 1.0 - STABILITY_MARGIN
    try:
        if not stable:
            raise NumericalError("no infinite gramian")
        W = _lyapunov(A.T, C.T @ C, "observability")
        kind = "infinite"
    except NumericalError:
        W = np.zeros((n, n))
        CA = C.copy()
        for _ in range(n):
            W += CA.T @ CA
            CA = CA @ A
            if float(np.abs(CA).max()) > 1e150:
                break
        kind = "finite n-step"
    ev = np.clip(la.eigvalsh(0.5 * (W + W.T)), 0.0, None)
    top = float(ev[-1])
    rank = int(np.sum(ev > top * n * np.finfo(float).eps)) if top > 0 else 0
    cond = float(top / ev[0]) if ev[0] > 0 else float("inf")
    margins.setflags(write=False)
    return ObservabilityReport(
        observable=not bad,
        detectable=detectable,
        condition_number=cond,
        rank=rank,
        unobservable_poles=tuple(bad),
        pbh_margins=margins,
        gramian=kind,
    )
