"""The per-mode agreement of an LVDT observer and an accelerometer observer (the frame part).

The ``agreement`` frame itself (:class:`server.messages.AgreementMessage`) lists one
:class:`ModeAgreement` per mode matched between the two models;
:mod:`server.services.agreement` computes them.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["AgreementState", "ModeAgreement"]

Num = float | None

AgreementState = Literal["agree", "disagree", "warming_up"]
"""agree: every compared quantity within k sigma; disagree: one beyond it; warming_up:
not yet both trackers' estimates and the amplitude window."""


class ModeAgreement(BaseModel):
    """One mode seen by both observers: their tracked values and how far apart they are."""

    model_config = ConfigDict(frozen=True, ser_json_inf_nan="null")

    lvdt_mode: int = Field(description="The mode's index in the LVDT model.")
    acc_mode: int = Field(description="The matched mode's index in the accelerometer model.")
    reference_frequency_hz: float = Field(description="The LVDT model's frequency of the mode.")
    state: AgreementState
    lvdt_frequency_hz: Num = None
    acc_frequency_hz: Num = None
    frequency_sigmas: Num = Field(
        None, description="|f_lvdt - f_acc| over the two trackers' combined sigma."
    )
    lvdt_damping_ratio: Num = None
    acc_damping_ratio: Num = None
    damping_sigmas: Num = Field(None, description="Like frequency_sigmas, for the damping ratio.")
    lvdt_amplitude_m: Num = Field(
        None, description="RMS of the mode's displacement at its main readout, m (or rad)."
    )
    acc_amplitude_m: Num = Field(
        None, description="The same from the accelerometer observer: acceleration over w^2."
    )
    amplitude_ratio: Num = Field(None, description="acc_amplitude_m / lvdt_amplitude_m.")
    amplitude_sigmas: Num = Field(
        None,
        description="|ln amplitude_ratio| over its sigma (the calibration tolerance and the "
        "ratio's scatter over the window).",
    )
    worst: Literal["frequency", "damping", "amplitude"] | None = Field(
        None, description="The quantity furthest apart, in sigmas."
    )
    message: str = Field("", description="The verdict in a sentence.")
