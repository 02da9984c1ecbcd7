"""Order choice of :func:`observer.n4sid` when the caller gives none.

Bauer's singular value criterion on the canonical correlations (above the saturated ones,
when there are any); when it is lowest at no state with none saturated (the correlations
fall slowly from just below 1, as on the CD player arm), the order is chosen by simulation
fit on held-out data instead (:func:`_order_by_validation`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ._model_fit import fit_percent, simulate
from ._realisation import _realise
from ._subspace_data import _Data, _horizon
from ._subspace_step import _poles_from_gamma, _select_poles, _subspace
from .errors import IdentificationError
from .types import FloatArray

# highest order the held-out validation tries (each candidate is one least-squares fit)
_VALIDATION_CAP = 40
# points of mean validation fit an order may lose to the best and still be preferred
_TOLERANCE = 3.0


def _choose_order(
    ud: list[FloatArray], yd: list[FloatArray], n_cap: int
) -> tuple[int, str, FloatArray, FloatArray, int, bool]:
    """Order from Bauer's singular value criterion on the CVA canonical correlations.

    ``SVC(n) = sigma_(n+1)^2 + d(n) log(T) / T`` with ``d(n) = 2 n (m + p)`` and ``T``
    the number of block columns; the order is its minimiser below ``n_cap``
    (D. Bauer, "Order estimation for subspace methods", *Automatica* 37 (2001),
    1561-1573, eq. 9 and Theorem 4, p. 1566: consistent for ``C(T) = log T``). The
    canonical correlations are those of the future outputs (the future inputs projected
    out) with the past, on a horizon of 40 block rows (the slow modes need the span).
    Returns the order, the reason, the correlations, the criterion, the horizon, and
    whether the choice is doubtful (the criterion is lowest at no state at all, with no
    saturated correlation to explain it: the record's dynamics are not resolved).
    """
    m, p = ud[0].shape[0], yd[0].shape[0]
    n_dec = max(a.shape[1] for a in ud)
    i = int(min(40, max(2, (n_dec + 1) // (4 * (m + p) + 2))))
    _, cc = _subspace(ud, yd, i, "CVA")
    cc = np.clip(cc, 0.0, 1.0)
    T = sum(max(0, a.shape[1] - 2 * i + 1) for a in ud)
    n, reason, crit, doubtful = _pick_order(cc, m, p, T, n_cap, i)
    return n, reason, cc.astype(np.float64), crit, i, doubtful


def _pick_order(
    cc: FloatArray, m: int, p: int, T: int, n_cap: int, i: int
) -> tuple[int, str, FloatArray, bool]:
    """Bauer's minimiser for canonical correlations ``cc`` (largest first) of ``T`` columns.

    Returns the order, the reason, the criterion and whether the choice is doubtful.
    """
    n_top = int(min(n_cap, i * p - 1, cc.size - 1))
    nn = np.arange(n_top + 1)
    price = 2.0 * (m + p) * math.log(T) / T
    crit = cc[nn] ** 2 + nn * price
    n_bauer = max(1, int(np.argmin(crit)))
    # saturated correlations (1 - c^2 below 1e-3: states the data determine almost
    # without noise, as with many low-noise accelerometers) make the criterion rise
    # from n = 0, since no state can lower a squared correlation that stays at 1: the
    # minimum is then taken above them
    n_sat = int(np.sum(1.0 - cc[: n_top + 1] ** 2 < 1e-3))
    head = (
        f"Bauer's singular value criterion (Automatica 37, 2001) on the canonical "
        f"correlations of {i} block rows, T = {T}"
    )
    doubtful = int(np.argmin(crit)) == 0 and n_sat == 0
    if doubtful:
        n = 1
        why = (
            "minimum at order 0 (no state lowers the next squared correlation by its "
            "price, and none is saturated), clamped to 1; doubtful: give the order"
        )
    elif n_bauer >= n_sat or n_sat >= n_top:
        n = min(max(n_bauer, n_sat, 1), n_top)
        why = f"minimum at order {n} of {n_top}"
    else:
        n = n_sat + int(np.argmin(crit[n_sat:]))
        why = (
            f"{n_sat} correlations saturated (1 - c^2 < 1e-3), where the criterion "
            f"alone picks {n_bauer}: minimum above them, at order {n} of {n_top}"
        )
    reason = (
        f"{head}: {why} (correlations {n} and {n + 1}: {cc[n - 1]:.6g}, {cc[n]:.6g}); "
        f"a state is kept when it lowers the next squared correlation by more than "
        f"{price:.2g}"
    )
    return n, reason, crit.astype(np.float64), doubtful


def _order_by_validation(
    data: _Data, dt: float, weighting: str, enforce_stability: bool, n_cap: int
) -> tuple[int, str] | None:
    """Order by simulation fit on held-out data, when the canonical correlations do not tell.

    Each segment's first 2/3 estimate a model at every candidate order (the subspace
    poles, residues by least squares at the data's rate: no refinement) that is
    simulated from rest over the whole segment and scored on the last 1/3; the order
    is the lowest whose mean validation fit is within ``_TOLERANCE`` points of the best
    (the fits scatter by 2-5 points from one order to the next on the CD player arm's
    341 validation samples, so the best alone is chance). ``None``
    when the estimation part is too short for a subspace step of useful horizon.
    """
    split = [int(a.shape[1] * 2 // 3) for a in data.us]
    est = replace(
        data,
        us=[a[:, :k] for a, k in zip(data.us, split, strict=True)],
        ys=[b[:, :k] for b, k in zip(data.ys, split, strict=True)],
        ud=[a[:, : k // data.q] for a, k in zip(data.ud, split, strict=True)],
        yd=[b[:, : k // data.q] for b, k in zip(data.yd, split, strict=True)],
    )
    try:
        i = _horizon(est, None, min(n_cap, _VALIDATION_CAP), None)
    except IdentificationError:
        return None
    n_top = min(n_cap, _VALIDATION_CAP, i * data.p - 1)
    if n_top < 2:
        return None
    U, s = _subspace(est.ud, est.yd, i, weighting)
    cands = list(range(1, n_top + 1))
    fits = []
    for n in cands:
        lam, shapes = _poles_from_gamma(U, s, n, data.p)
        poles, shapes = _select_poles(lam, shapes, dt * data.q, enforce_stability)
        A, B, C, D, _, _, _ = _realise(est.us, est.ys, poles, shapes, dt)
        res, ref = [], []
        for u, y, k in zip(data.us, data.ys, split, strict=True):
            e = (y - simulate(A, B, C, D, u))[:, k:]
            res.append(e - e.mean(axis=1, keepdims=True))
            ref.append(y[:, k:])
        fit = float(np.mean(fit_percent(res, ref)))
        fits.append(fit if math.isfinite(fit) else -math.inf)
    best = max(fits)
    n = next(c for c, f in zip(cands, fits, strict=True) if f >= best - _TOLERANCE)
    table = ", ".join(f"{c}: {f:.1f}" for c, f in zip(cands, fits, strict=True))
    why = (
        f"simulation fit on held-out data (each segment's last third, models of the "
        f"first two thirds from the subspace poles): order {n}, the lowest within {_TOLERANCE:g} "
        f"points of the best {best:.1f} % (order: mean fit % {table})"
    )
    return n, why
