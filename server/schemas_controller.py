"""Bodies of ``POST /api/models/{id}/controller`` (the LQG design) and its answer."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "BandRms",
    "ControllerDesign",
    "ControllerExports",
    "ControllerMode",
    "ControllerPole",
    "ControllerRequest",
    "ControllerRobustness",
]


class ControllerRequest(BaseModel):
    """The weights of an LQG design: a target damping or a weight per mode, a limit per coil."""

    model_config = ConfigDict(extra="forbid", strict=True)

    target_damping: list[float | None] | None = Field(
        None,
        description="One entry per mode of the model's mode table: the closed-loop damping "
        "ratio in (0, 1] the mode must reach, or null to leave it alone. Give this or "
        "mode_weights.",
    )
    mode_weights: list[float] | None = Field(
        None, description="One LQR weight >= 0 per mode (instead of target_damping)."
    )
    effort_limits: list[float] | None = Field(
        None,
        description="One drive budget per coil, in its units (N, N m): Bryson's rule "
        "R = diag(1 / limit^2). Default 1 each.",
    )
    export_rate_hz: float | None = Field(
        None, gt=0, description="Rate of the export links (default: the model's)."
    )
    min_disk_margin: float = Field(0.5, ge=0, description="Loops below are refused.")
    band_hz: tuple[float, float] = Field(
        (0.05, 0.5), description="Band of the RMS comparison (the microseism band)."
    )


class _Out(BaseModel):
    model_config = ConfigDict(ser_json_inf_nan="null")


class ControllerMode(_Out):
    """One mode: open loop, under the SISO loops and under the LQG."""

    index: int
    frequency_hz: float
    open_damping: float
    siso_damping: float | None
    lqg_damping: float
    lqg_frequency_hz: float
    target_damping: float | None
    weight: float


class ControllerPole(_Out):
    """A closed-loop pole (upper half plane), discrete and as frequency and damping."""

    real: float
    imag: float
    frequency_hz: float | None
    damping_ratio: float


class ControllerRobustness(_Out):
    """MIMO robustness of the loop on the model (symmetric disk margins)."""

    disk_margin: float
    disk_margin_coils: float
    disk_margin_sensors: float
    sensitivity_peak: float = Field(description="Peak singular value of the input sensitivity.")
    siso_disk_margin: float | None


class BandRms(_Out):
    """RMS of each sensor in the band: open loop, SISO loops, LQG (model units)."""

    band_hz: list[float]
    outputs: list[str]
    open: list[float | None]
    siso: list[float | None]
    lqg: list[float | None]
    basis: str


class ControllerExports(_Out):
    """Links to the controller for the real-time system."""

    rate_hz: float
    statespace: str = Field(description="Discrete state-space JSON (modescope.controller/1).")
    sos: str = Field(description="Second-order sections per coil/sensor pair.")


class ControllerDesign(_Out):
    """``POST /api/models/{id}/controller``."""

    id: str
    model: str
    sample_rate_hz: float
    iterations: int
    inputs: list[str]
    outputs: list[str]
    modes: list[ControllerMode]
    closed_loop_poles: list[ControllerPole]
    robustness: ControllerRobustness
    band_rms: BandRms | None = Field(description="null when the model has no SISO loop pairs.")
    siso_gains: list[float] | None
    exports: ControllerExports
