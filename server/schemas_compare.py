"""The answer of ``GET /api/compare``: two models side by side (the paper's Figs. 3, 4, 6)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from .messages import ComplexMatrix

__all__ = ["CompareMode", "CompareResult", "ComparedModel", "MatchedMode", "UnmatchedMode"]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True)


class CompareMode(_Frozen):
    """One mode of a compared model and the rows of its ``modal_response`` that are its states."""

    index: int
    frequency_hz: float | None
    damping_ratio: float | None
    is_real: bool
    states: list[int]


class ComparedModel(_Frozen):
    """One of the two models: its identity, Fig. 4, Fig. 3 on the shared channels, Fig. 6."""

    id: str
    name: str
    suspension: str
    sample_rate_hz: float
    order: int
    inputs: list[str]
    outputs: list[str]
    hankel_singular_values: list[float] = Field(description="Descending (Fig. 4).")
    modes: list[CompareMode] = Field(description="The model's mode table, by frequency.")
    response: ComplexMatrix = Field(
        description="Bode matrix on common_outputs x common_inputs x freq_hz (Fig. 3)."
    )
    modal_response: ComplexMatrix = Field(
        description="From each common input to each estimated modal state, "
        "(n_states, n_common_inputs, n_freq) (Fig. 6)."
    )


class MatchedMode(_Frozen):
    """Mode ``a`` of model A matched with mode ``b`` of model B."""

    a: int = Field(description="Index in a.modes.")
    b: int = Field(description="Index in b.modes.")
    frequency_a_hz: float
    frequency_b_hz: float
    frequency_difference_hz: float = Field(description="f_b - f_a.")
    frequency_difference_percent: float | None = Field(description="100 (f_b - f_a) / f_a.")
    damping_a: float
    damping_b: float
    damping_difference: float = Field(description="zeta_b - zeta_a.")
    mac: float = Field(description="Modal assurance criterion of the shapes on common_outputs.")
    cost: float = Field(description="|f_a - f_b| / max(f_a, f_b) + 1 - MAC.")


class UnmatchedMode(_Frozen):
    """A mode of one model that has no partner in the other."""

    index: int
    frequency_hz: float | None
    damping_ratio: float | None
    is_real: bool


class CompareResult(_Frozen):
    """``GET /api/compare?a=&b=``: the matched mode table and both models' figures."""

    a: ComparedModel
    b: ComparedModel
    common_inputs: list[str]
    common_outputs: list[str]
    differences: list[str] = Field(description="What differs between the two, in sentences.")
    freq_hz: list[float] = Field(description="The shared frequency grid of the responses.")
    max_cost: float = Field(description="The matching's gate: dearer couples are not pairs.")
    pairs: list[MatchedMode] = Field(description="One-to-one (Hungarian) matches, in a's order.")
    unmatched_a: list[UnmatchedMode]
    unmatched_b: list[UnmatchedMode]
