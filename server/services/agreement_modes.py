"""The modes an LVDT and an accelerometer model share (:mod:`.agreement`'s geometry).

Each model's sensor kind from its output names, its modes' modal ``C`` columns by degree of
freedom, and the pairing of two models' modes through :func:`observer.match_modes`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from observer import ComplexArray, match_modes, modal_form, model_from_document

__all__ = ["MATCH_TOLERANCE", "Kind", "ModeGeometry", "ModelSensors", "pair_modes", "sensor_kind"]

#: Modes of the two models are the same mode when their frequencies differ by less.
MATCH_TOLERANCE = 0.05

Kind = Literal["lvdt", "acc"]
_SUFFIX: dict[str, Kind] = {"Lvdt": "lvdt", "Acc": "acc"}


def sensor_kind(outputs: Sequence[str]) -> Kind | None:
    """Return ``"lvdt"`` or ``"acc"`` when every output name ends so, else None."""
    kinds = set()
    for name in outputs:
        base = name.rsplit("/", 1)[-1]
        kinds.add(next((k for s, k in _SUFFIX.items() if base.endswith(s)), None))
    return next(iter(kinds)) if len(kinds) == 1 else None


def _dof(name: str) -> str:
    base = name.rsplit("/", 1)[-1]
    for s in _SUFFIX:
        if base.endswith(s):
            return base[: -len(s)]
    return base


@dataclass(frozen=True)
class ModeGeometry:
    """One resonance of a model: its reference and its modal ``C`` columns by readout."""

    position: int  # in the model's static mode table (the BlockEvent's order)
    index: int
    frequency_hz: float
    damping_ratio: float
    c0: dict[str, float]  # degree of freedom (x, z, ty) -> C_modal[row, first state]
    c1: dict[str, float]

    @property
    def shape(self) -> ComplexArray:
        """The mode's shape at its readouts, in :attr:`c0`'s order (``c0 + i c1``)."""
        return np.array([self.c0[d] + 1j * self.c1[d] for d in self.c0], dtype=np.complex128)

    @property
    def is_real(self) -> bool:
        """False: only pole pairs are compared."""
        return False


@dataclass(frozen=True)
class ModelSensors:
    """A model of the session: its sensor kind and its modes' geometry."""

    model_id: str
    kind: Kind
    modes: tuple[ModeGeometry, ...]

    @classmethod
    def from_document(
        cls, model_id: str, doc: Mapping[str, Any], refs: Sequence[Mapping[str, Any]]
    ) -> ModelSensors | None:
        """Build it from the model document and the session's static mode table."""
        model = model_from_document(dict(doc))
        kind = sensor_kind(model.output_names)
        if kind is None:
            return None
        modal = modal_form(model)
        by_index = {m.index: m for m in modal.modes}
        dofs = [_dof(n) for n in model.output_names]
        C = modal.model.C
        out = []
        for pos, r in enumerate(refs):
            m = by_index.get(int(r["index"]))
            if m is None or len(m.states) != 2:
                continue
            s0, s1 = m.states
            out.append(
                ModeGeometry(
                    position=pos,
                    index=m.index,
                    frequency_hz=float(r["frequency_hz"]),
                    damping_ratio=float(r["damping_ratio"]),
                    c0={d: float(C[i, s0]) for i, d in enumerate(dofs)},
                    c1={d: float(C[i, s1]) for i, d in enumerate(dofs)},
                )
            )
        return cls(model_id, kind, tuple(out))


def pair_modes(
    a: ModelSensors, b: ModelSensors, tolerance: float = MATCH_TOLERANCE
) -> list[tuple[ModeGeometry, ModeGeometry]]:
    """Pair the modes of two models: :func:`observer.match_modes` on their shared readouts.

    One assignment by frequency and shape (the shapes at the degrees of freedom both
    models read: an accelerometer's is ``-w^2`` times the LVDT's, the same MAC), then only
    the pairs within ``tolerance`` in frequency: the two observers watch the same
    mechanics, so the same mode has the same frequency in both.
    """
    if not a.modes or not b.modes:
        return []
    da, db = list(a.modes[0].c0), list(b.modes[0].c0)
    common = [d for d in da if d in db]
    if not common:
        return []
    matching = match_modes(
        a.modes,
        b.modes,
        outputs_a=[da.index(d) for d in common],
        outputs_b=[db.index(d) for d in common],
    )
    return [
        (a.modes[p.a], b.modes[p.b])
        for p in matching.pairs
        if abs(p.frequency_b_hz / p.frequency_a_hz - 1.0) <= tolerance
    ]
