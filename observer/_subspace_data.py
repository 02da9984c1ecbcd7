"""Around the subspace step of :func:`observer.n4sid`: arguments, scaling, band and rate.

Step 1 of the module notes of :mod:`observer.subspace` (unit-variance channels, the band
of interest, the decimation), the block rows of step 2, and the model back in data
units.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._subspace_step import _band_hz, _decimate
from .errors import DimensionError, IdentificationError
from .types import FloatArray, StateSpaceModel

_WEIGHTINGS = ("N4SID", "MOESP", "CVA")


class _Timer:
    """Wall-clock seconds per stage, and the caller's progress callback."""

    def __init__(self, progress: Callable[[float], None] | None) -> None:
        self.start = time.perf_counter()
        self.timings: dict[str, float] = {}
        self.progress = progress

    def tick(self, name: str, frac: float) -> None:
        self.timings[name] = time.perf_counter() - self.start - sum(self.timings.values())
        if self.progress is not None:
            self.progress(frac)


def _check_arguments(
    dt_s: float, weighting: str, order: int | None, decimation: int | None, ranks: str
) -> float:
    dt = float(dt_s)
    if not math.isfinite(dt) or dt <= 0:
        raise DimensionError(f"dt_s must be a positive number of seconds, got {dt_s}")
    if weighting not in _WEIGHTINGS:
        raise IdentificationError(
            f"weighting is {weighting!r}, expected one of {', '.join(_WEIGHTINGS)}"
        )
    if ranks not in ("data", "one"):
        raise IdentificationError(f"residue_ranks is {ranks!r}, expected 'data' or 'one'")
    if order is not None and (int(order) != order or order < 1):
        raise IdentificationError(f"order must be a positive integer, got {order}")
    if decimation is not None and (int(decimation) != decimation or decimation < 1):
        raise IdentificationError(f"decimation must be a positive integer, got {decimation}")
    return dt


@dataclass(frozen=True)
class _Data:
    """Unit-variance segments and how they were made.

    ``us``/``ys`` as measured (offsets kept), ``ud``/``yd`` centred and decimated by
    ``q`` for the subspace step; ``su``/``sy`` the scales, ``band`` the coherent band.
    """

    us: list[FloatArray]
    ys: list[FloatArray]
    ud: list[FloatArray]
    yd: list[FloatArray]
    su: FloatArray
    sy: FloatArray
    band: float
    q: int

    @property
    def m(self) -> int:
        return int(self.us[0].shape[0])

    @property
    def p(self) -> int:
        return int(self.ys[0].shape[0])


def _prepare(
    us: list[FloatArray], ys: list[FloatArray], dt: float, decimation: int | None
) -> _Data:
    """Step 1 of the module notes: scale, find the band, decimate."""
    # scale: identification is done in unit-variance channels; the subspace step sees
    # centred data, the later steps fit each segment's offset (exact for data at rest)
    fs = 1.0 / dt
    uc = [a - a.mean(axis=1, keepdims=True) for a in us]
    yc = [b - b.mean(axis=1, keepdims=True) for b in ys]
    su = np.sqrt(np.mean(np.hstack(uc) ** 2, axis=1))
    sy = np.sqrt(np.mean(np.hstack(yc) ** 2, axis=1))
    su[su == 0] = 1.0
    sy[sy == 0] = 1.0
    uc = [a / su[:, None] for a in uc]
    yc = [b / sy[:, None] for b in yc]
    band, band_dec = _band_hz(uc, yc, fs)
    q = int(decimation) if decimation is not None else max(1, int(fs / (4.0 * band_dec)))
    return _Data(
        us=[a / su[:, None] for a in us],
        ys=[b / sy[:, None] for b in ys],
        ud=[_decimate(a, q) for a in uc],
        yd=[_decimate(b, q) for b in yc],
        su=su,
        sy=sy,
        band=band,
        q=q,
    )


def _horizon(data: _Data, horizon: int | None, n_req: int, order: int | None) -> int:
    """Block rows of the subspace step, checked against the data and the order."""
    m, p = data.m, data.p
    n_dec = [a.shape[1] for a in data.ud]
    if horizon is None:
        # four times the order's block rows: the slow modes need the span, and the
        # Gram matrix costs only (2 i (m + p))^2 N
        i = max(math.ceil(4 * n_req / p), 15)
        i = int(min(i, max(2, (max(n_dec) + 1) // (4 * (m + p) + 2))))
    else:
        i = int(horizon)
        if i != horizon or i < 1:
            raise IdentificationError(f"horizon must be a positive integer, got {horizon}")
    cols = sum(max(0, nd - 2 * i + 1) for nd in n_dec)
    need = 2 * i * (m + p)
    if cols < need:
        raise IdentificationError(
            f"too few samples for horizon {i}: the block Hankel matrix has {cols} columns "
            f"but needs at least {need} (2 i (m + p)); segments have "
            f"{[a.shape[1] for a in data.us]} samples ({n_dec} after decimation by {data.q})"
        )
    n_max = i * p
    if order is not None and order > n_max - 1:
        raise IdentificationError(
            f"order {order} is above what the data support with horizon {i}: "
            f"at most {n_max - 1} (i p - 1); give a longer horizon or a lower order"
        )
    return i


def _unscale(
    data: _Data,
    mats: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    dt: float,
    names: tuple[tuple[str, ...], tuple[str, ...]],
    metadata: dict[str, Any],
) -> StateSpaceModel:
    """Return the model ``(A, B, C, D, K, Re)`` in data units (``y = Sy y'``, ``u = Su u'``)."""
    A, B, C, D, K, Re = mats
    su, sy = data.su, data.sy
    Rs = Re * sy[:, None] * sy[None, :]
    return StateSpaceModel(
        A=A,
        B=B / su[None, :],
        C=C * sy[:, None],
        D=D * sy[:, None] / su[None, :],
        dt_s=dt,
        K=K / sy[None, :],
        noise_covariance=0.5 * (Rs + Rs.T),
        input_names=names[0],
        output_names=names[1],
        name="n4sid",
        metadata=metadata,
    )
