"""Mode-by-mode comparison of two models: the modal assurance criterion and a matching.

Two identified models of one suspension (or of two suspensions of one family, as the
paper's WE and WI inverted pendulums, its Figs. 3, 4 and 6) hold "the same" modes at
slightly different frequencies, in a different order and with some modes only one of them
found. :func:`match_modes` pairs them one to one with the Hungarian assignment
(ARCHITECTURE example 6, ``scipy.optimize.linear_sum_assignment``) on a cost that adds the
relative frequency difference and ``1 - MAC`` of the output shapes; a pair dearer than
``max_cost`` is left unmatched on both sides.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.optimize import linear_sum_assignment

from . import _validation as check
from .errors import DimensionError
from .types import ComplexArray, FloatArray

__all__ = ["DEFAULT_MAX_MATCH_COST", "ModeMatching", "ModePair", "match_modes", "modal_assurance"]

#: A pair whose cost (relative frequency difference + 1 - MAC) is above this is no pair:
#: e.g. 20 % apart in frequency with MAC 0.9, or MAC 0.7 at the same frequency. Measured on
#: the simulator's family (exact models, ``superattenuator_plant(0)`` against 1, 2 and 3):
#: the dearest true pair costs 0.26 (IP-x of plants 0 and 3, 15 % apart, MAC 0.89), which
#: must match, as the paper sets WE beside WI. With three LVDTs the modes of one degree of
#: freedom have nearly one shape, so the frequency decides against a spurious mode: the
#: n4sid models of plants 2 and 3 miss the 0.596 Hz chain-ty4 mode and hold one near
#: 0.46 Hz instead, at cost 0.30 and 0.44 from it (the first is paired, and shows -22 %).
#: Plants 2 and 3 mix their IP x and z modes differently (MAC 0.62-0.64): at 0.3 those two
#: pairs (cost 0.45, 0.49) stay unmatched, as their shapes say; a caller raises the gate.
DEFAULT_MAX_MATCH_COST = 0.3


class ModeLike(Protocol):
    """What :func:`match_modes` reads of a mode (:class:`observer.Mode` has it all)."""

    @property
    def frequency_hz(self) -> float: ...

    @property
    def damping_ratio(self) -> float: ...

    @property
    def shape(self) -> ComplexArray: ...

    @property
    def is_real(self) -> bool: ...


# The price of an assignment the gate forbids (a real pole against a pair): never chosen,
# since leaving both modes unmatched costs at most ``max_cost``.
_FORBIDDEN = 1e6


def modal_assurance(shapes_a: ComplexArray, shapes_b: ComplexArray) -> FloatArray:
    """Modal assurance criterion between every shape of one set and every shape of another.

    Parameters
    ----------
    shapes_a : (n_a, p) complex array
        One mode shape per row (e.g. :attr:`observer.Mode.shape` at ``p`` outputs).
    shapes_b : (n_b, p) complex array
        The other set, at the same ``p`` outputs in the same order.

    Returns
    -------
    mac : (n_a, n_b) array
        ``|a^H b|^2 / ((a^H a)(b^H b))``, in [0, 1]: 1 for shapes equal up to a complex
        factor, 0 for orthogonal shapes (Allemang & Brown 1982, "A correlation coefficient
        for modal vector analysis", Proc. 1st IMAC, pp. 110-116; Allemang 2003, Sound and
        Vibration 37(8), p. 14). A zero shape has MAC 0 with every shape.

    Raises
    ------
    DimensionError
        When the arrays are not two-dimensional with the same number of columns, or hold
        non-finite values.
    """
    a = np.asarray(shapes_a, dtype=np.complex128)
    b = np.asarray(shapes_b, dtype=np.complex128)
    for name, x in (("shapes_a", a), ("shapes_b", b)):
        if x.ndim != 2:
            raise DimensionError(f"{name} must be (n_modes, n_outputs), got shape {x.shape}")
        if not np.all(np.isfinite(x)):
            raise DimensionError(f"{name} holds non-finite values")
    if a.shape[1] != b.shape[1]:
        raise DimensionError(
            f"shapes_a has {a.shape[1]} outputs and shapes_b {b.shape[1]}: compare shapes "
            "at the same outputs"
        )
    cross = np.abs(a.conj() @ b.T) ** 2
    na = np.sum(np.abs(a) ** 2, axis=1)
    nb = np.sum(np.abs(b) ** 2, axis=1)
    denom = na[:, None] * nb[None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        mac = np.where(denom > 0, cross / np.where(denom > 0, denom, 1.0), 0.0)
    return np.asarray(np.clip(mac, 0.0, 1.0), dtype=np.float64)


@dataclass(frozen=True)
class ModePair:
    """Two modes matched across models ``a`` and ``b``.

    Attributes
    ----------
    a, b : int
        Positions in the two mode sequences given to :func:`match_modes`.
    frequency_a_hz, frequency_b_hz : float
        Their frequencies.
    damping_a, damping_b : float
        Their damping ratios.
    mac : float
        Modal assurance criterion of their output shapes.
    cost : float
        ``|f_a - f_b| / max(f_a, f_b) + 1 - mac``, what the assignment minimised.
    """

    a: int
    b: int
    frequency_a_hz: float
    frequency_b_hz: float
    damping_a: float
    damping_b: float
    mac: float
    cost: float

    @property
    def frequency_difference_hz(self) -> float:
        """``f_b - f_a``."""
        return self.frequency_b_hz - self.frequency_a_hz

    @property
    def damping_difference(self) -> float:
        """``zeta_b - zeta_a``."""
        return self.damping_b - self.damping_a


@dataclass(frozen=True)
class ModeMatching:
    """The one-to-one matching of two mode sets.

    Attributes
    ----------
    pairs : tuple of ModePair
        Matched modes, in the order of ``a``.
    unmatched_a, unmatched_b : tuple of int
        Positions of the modes of each set left without a partner.
    mac : (n_a, n_b) array
        The MAC of every shape of ``a`` against every shape of ``b``.
    cost : (n_a, n_b) array
        The assignment cost of every couple (``inf`` where a real pole meets a pair).
    max_cost : float
        The gate used.
    """

    pairs: tuple[ModePair, ...]
    unmatched_a: tuple[int, ...]
    unmatched_b: tuple[int, ...]
    mac: FloatArray
    cost: FloatArray
    max_cost: float


def _shapes(modes: Sequence[ModeLike], outputs: Sequence[int] | None, name: str) -> ComplexArray:
    if not modes:
        return np.zeros((0, 0 if outputs is None else len(outputs)), dtype=np.complex128)
    p = modes[0].shape.size
    if any(m.shape.size != p for m in modes):
        raise DimensionError(f"the modes of {name} do not all have shapes of {p} outputs")
    idx = list(range(p)) if outputs is None else [int(i) for i in outputs]
    bad = [i for i in idx if not 0 <= i < p]
    if bad:
        raise DimensionError(f"outputs_{name} {bad} out of range for shapes of {p} outputs")
    return np.array([m.shape[idx] for m in modes], dtype=np.complex128).reshape(len(modes), -1)


def match_modes(
    modes_a: Sequence[ModeLike],
    modes_b: Sequence[ModeLike],
    *,
    outputs_a: Sequence[int] | None = None,
    outputs_b: Sequence[int] | None = None,
    max_cost: float = DEFAULT_MAX_MATCH_COST,
) -> ModeMatching:
    """Match the modes of two models one to one by frequency and shape.

    Parameters
    ----------
    modes_a, modes_b : sequence of Mode
        The two mode tables (:func:`observer.modal_form` ``.modes``, or anything with their
        ``frequency_hz``, ``damping_ratio``, ``shape`` and ``is_real``), any lengths.
    outputs_a, outputs_b : sequence of int, optional
        Which entries of each model's shapes to compare, in matching order (the outputs
        the two models share); default all, which needs the same outputs in both.
    max_cost : float
        The gate: a couple dearer than this is not a pair. Positive.

    Returns
    -------
    ModeMatching
        The pairs minimising the total cost ``|f_a - f_b| / max(f_a, f_b) + 1 - MAC``
        with every mode either in one pair or unmatched at a price of ``max_cost / 2``
        (so a couple dearer than ``max_cost`` is better left as two unmatched modes).
        A real pole never pairs with a complex pair.

    Raises
    ------
    DimensionError
        On shapes of different lengths, an output index out of range, or a ``max_cost``
        that is not positive and finite.

    Notes
    -----
    The gate is an assignment with a price for leaving a mode alone, written as the usual
    square augmentation with dummy rows and columns: a matrix of size ``n_a + n_b`` with
    ``cost`` in its top-left block, ``max_cost / 2`` on the diagonals of the two
    "unmatched" blocks (forbidden elsewhere) and zero in the dummy-dummy block, solved by
    ``scipy.optimize.linear_sum_assignment`` (Crouse 2016, "On implementing 2D rectangular
    assignment algorithms", IEEE Trans. Aerosp. Electron. Syst. 52(4), pp. 1679-1696). The
    brute-force test in ``tests/observer/test_compare.py`` checks the optimum.
    """
    max_cost = check.positive_number("max_cost", max_cost)
    sa = _shapes(modes_a, outputs_a, "a")
    sb = _shapes(modes_b, outputs_b, "b")
    na, nb = len(modes_a), len(modes_b)
    mac = modal_assurance(sa, sb) if na and nb else np.zeros((na, nb))
    fa = np.array([m.frequency_hz for m in modes_a], dtype=np.float64)
    fb = np.array([m.frequency_hz for m in modes_b], dtype=np.float64)
    top = np.maximum(np.maximum(fa[:, None], fb[None, :]), 1e-300)
    cost = np.abs(fa[:, None] - fb[None, :]) / top + (1.0 - mac)
    real_a = np.array([m.is_real for m in modes_a], dtype=bool)
    real_b = np.array([m.is_real for m in modes_b], dtype=bool)
    cost = np.where(real_a[:, None] != real_b[None, :], np.inf, cost)
    big = np.full((na + nb, na + nb), _FORBIDDEN)
    big[:na, :nb] = np.where(np.isfinite(cost), cost, _FORBIDDEN)
    big[np.arange(na), nb + np.arange(na)] = max_cost / 2
    big[na + np.arange(nb), np.arange(nb)] = max_cost / 2
    big[na:, nb:] = 0.0
    rows, cols = linear_sum_assignment(big)
    pairs = [
        ModePair(
            a=int(i),
            b=int(j),
            frequency_a_hz=float(fa[i]),
            frequency_b_hz=float(fb[j]),
            damping_a=float(modes_a[int(i)].damping_ratio),
            damping_b=float(modes_b[int(j)].damping_ratio),
            mac=float(mac[i, j]),
            cost=float(cost[i, j]),
        )
        for i, j in zip(rows, cols, strict=True)
        if i < na and j < nb
    ]
    got_a = {p.a for p in pairs}
    got_b = {p.b for p in pairs}
    mac.setflags(write=False)
    cost.setflags(write=False)
    return ModeMatching(
        pairs=tuple(sorted(pairs, key=lambda p: p.a)),
        unmatched_a=tuple(i for i in range(na) if i not in got_a),
        unmatched_b=tuple(j for j in range(nb) if j not in got_b),
        mac=mac,
        cost=cost,
        max_cost=float(max_cost),
    )
