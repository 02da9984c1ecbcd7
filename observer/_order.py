"""Order choice of :func:`observer.n4sid` when the caller gives none."""

from __future__ import annotations

import math

import numpy as np

from ._subspace_step import _subspace
from .types import FloatArray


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
