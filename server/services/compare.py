"""Two stored models side by side, as the paper's figures set WE beside WI.

:func:`compare_models` answers what the Compare view draws: each model's Hankel singular
values (Fig. 4), both Bode matrices on one frequency grid restricted to the channels the two
share (Fig. 3), each model's input-to-modal-state responses on the shared inputs (Fig. 6),
and the mode table matched one to one by :func:`observer.match_modes` on the shared outputs.
Every number comes from the observer's own functions through :func:`.models.model_response`
and the stored summaries; nothing here computes a response or a mode a second time.
"""

from __future__ import annotations

import math
from typing import Any

import observer

from .errors import InvalidInputError
from .models import StoredModel, frequency_grid, model_response

__all__ = ["COMPARE_POINTS", "compare_models", "differences"]

#: Frequencies of the compared responses (log-spaced): two models' figures in one answer.
COMPARE_POINTS = 120


def _names(values: list[str]) -> str:
    return ", ".join(values) if values else "none"


def differences(a: StoredModel, b: StoredModel) -> tuple[list[str], list[str], list[str]]:
    """Return the shared inputs and outputs (in ``a``'s order) and sentences on what differs.

    Raises
    ------
    InvalidInputError
        When the two models share no input or no output: there is then no Bode cell and
        no mode shape to compare, and the sentence names both models' channels.
    """
    ma, mb = a.model, b.model
    ins = [n for n in ma.input_names if n in mb.input_names]
    outs = [n for n in ma.output_names if n in mb.output_names]
    for kind, common, xa, xb in (
        ("inputs", ins, ma.input_names, mb.input_names),
        ("outputs", outs, ma.output_names, mb.output_names),
    ):
        if not common:
            raise InvalidInputError(
                f"models {a.id} and {b.id} share no {kind}: {a.id} has {_names(list(xa))}, "
                f"{b.id} has {_names(list(xb))}; compare models of the same sensors and coils"
            )
    notes: list[str] = []
    for kind, common, xa, xb in (
        ("inputs", ins, ma.input_names, mb.input_names),
        ("outputs", outs, ma.output_names, mb.output_names),
    ):
        only_a = [n for n in xa if n not in common]
        only_b = [n for n in xb if n not in common]
        if only_a or only_b:
            notes.append(
                f"the {kind} differ: only {a.id} has {_names(only_a)}, only {b.id} has "
                f"{_names(only_b)}; the Bode matrices are overlaid on {_names(common)} only"
                + ("; the mode shapes are compared on those outputs" if kind == "outputs" else "")
            )
    if not math.isclose(ma.sample_rate_hz, mb.sample_rate_hz, rel_tol=1e-9):
        notes.append(
            f"the sample rates differ ({ma.sample_rate_hz:g} Hz and {mb.sample_rate_hz:g} Hz): "
            "the responses are drawn up to the lower one's 0.45 x rate"
        )
    if ma.n_states != mb.n_states:
        notes.append(f"the orders differ ({ma.n_states} and {mb.n_states} states)")
    return ins, outs, notes


def _restrict(matrix: dict[str, Any], rows: list[int] | None, cols: list[int]) -> dict[str, Any]:
    """Return the ``(rows, cols, n_freq)`` part of a rounded ``{"re", "im"}`` matrix."""

    def cut(part: list[Any]) -> list[Any]:
        keep = range(len(part)) if rows is None else rows
        return [[part[r][c] for c in cols] for r in keep]

    return {"re": cut(matrix["re"]), "im": cut(matrix["im"])}


def _side(
    entry: StoredModel, resp: dict[str, Any], ins: list[str], outs: list[str]
) -> dict[str, Any]:
    m = entry.model
    i_in = [m.input_names.index(n) for n in ins]
    i_out = [m.output_names.index(n) for n in outs]
    return {
        "id": entry.id,
        "name": entry.summary.get("name", "") or entry.id,
        "suspension": entry.summary.get("suspension", ""),
        "sample_rate_hz": m.sample_rate_hz,
        "order": m.n_states,
        "inputs": list(m.input_names),
        "outputs": list(m.output_names),
        "hankel_singular_values": entry.summary.get("hankel_singular_values") or [],
        "modes": resp["modes"],
        "response": _restrict(resp["response"], i_out, i_in),
        "modal_response": _restrict(resp["modal_response"], None, i_in),
    }


def _num(x: float) -> float | None:
    return x if math.isfinite(x) else None


def compare_models(
    a: StoredModel,
    b: StoredModel,
    *,
    n: int = COMPARE_POINTS,
    max_cost: float = observer.DEFAULT_MAX_MATCH_COST,
) -> dict[str, Any]:
    """Compare two stored models mode by mode and figure by figure.

    Parameters
    ----------
    a, b : StoredModel
        The two models (the same one twice is allowed: every mode matches itself, MAC 1).
    n : int
        Frequencies of the shared log grid (:func:`.models.frequency_grid`, up to 0.45 x
        the lower sample rate).
    max_cost : float
        The matching's gate (:func:`observer.match_modes`).

    Returns
    -------
    dict
        The fields of ``schemas_compare.CompareResult``.

    Raises
    ------
    InvalidInputError
        When the models share no input or no output (:func:`differences`), or ``n`` is out
        of range.
    observer.ObserverError
        When a modal form fails, or ``max_cost`` is not positive.
    """
    ins, outs, notes = differences(a, b)
    rate = min(a.model.sample_rate_hz, b.model.sample_rate_hz)
    freq_hz = frequency_grid(rate, n=n)
    ra, rb = model_response(a.model, freq_hz), model_response(b.model, freq_hz)
    modes_a = observer.modal_form(a.model).modes
    modes_b = observer.modal_form(b.model).modes
    match = observer.match_modes(
        modes_a,
        modes_b,
        outputs_a=[a.model.output_names.index(o) for o in outs],
        outputs_b=[b.model.output_names.index(o) for o in outs],
        max_cost=max_cost,
    )
    pairs = [
        {
            "a": p.a,
            "b": p.b,
            "frequency_a_hz": p.frequency_a_hz,
            "frequency_b_hz": p.frequency_b_hz,
            "frequency_difference_hz": p.frequency_difference_hz,
            "frequency_difference_percent": 100 * p.frequency_difference_hz / p.frequency_a_hz
            if p.frequency_a_hz > 0
            else None,
            "damping_a": p.damping_a,
            "damping_b": p.damping_b,
            "damping_difference": p.damping_difference,
            "mac": p.mac,
            "cost": p.cost,
        }
        for p in match.pairs
    ]

    def unmatched(modes: tuple[observer.Mode, ...], idx: tuple[int, ...]) -> list[dict[str, Any]]:
        return [
            {
                "index": i,
                "frequency_hz": _num(modes[i].frequency_hz),
                "damping_ratio": _num(modes[i].damping_ratio),
                "is_real": modes[i].is_real,
            }
            for i in idx
        ]

    return {
        "a": _side(a, ra, ins, outs),
        "b": _side(b, rb, ins, outs),
        "common_inputs": ins,
        "common_outputs": outs,
        "differences": notes,
        "freq_hz": ra["freq_hz"],
        "max_cost": match.max_cost,
        "pairs": pairs,
        "unmatched_a": unmatched(modes_a, match.unmatched_a),
        "unmatched_b": unmatched(modes_b, match.unmatched_b),
    }
