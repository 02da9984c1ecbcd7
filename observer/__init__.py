"""modescope observer core: pure numerics for identification and modal observers.

Imports numpy and scipy (python-control lazily, in :mod:`observer.interop` and
:mod:`observer.lqg`). The array
aliases (``FloatArray`` ...) are exported for recordings and server, which must not
define their own.
"""

from .changepoint import glr_buffer_length, glr_scan, glr_table_threshold
from .compare import (
    DEFAULT_MAX_MATCH_COST,
    ModeMatching,
    ModePair,
    match_modes,
    modal_assurance,
)
from .document import load_model_file, model_from_document, model_to_document, summarize_model
from .drift import (
    cusum_arl,
    cusum_threshold,
    cusum_update,
    nis_bounds,
    rate_threshold,
    whiteness,
    whiteness_bound,
)
from .errors import (
    DimensionError,
    IdentificationError,
    ModelDocumentError,
    NotObservableError,
    NumericalError,
    ObserverError,
)
from .frequency import TransferFunctionEstimate, bode_matrix, transfer_function_estimate
from .gramians import (
    ObservabilityReport,
    controllability_gramian,
    hankel_singular_values,
    observability,
    observability_gramian,
    spectral_radius,
)
from .interop import from_control, to_control
from .kalman import (
    KalmanGains,
    KalmanObserver,
    ObserverOutput,
    observer_system,
    steady_state_kalman,
)
from .lqg import (
    ControllerDesignError,
    ControllerSections,
    LoopComparison,
    LqgController,
    ModeComparison,
    ModeDamping,
    NonRobustLoopError,
    NotStabilizableError,
    compare_loops,
    controller_document,
    controller_sections,
    lqg_regulator,
    resample_controller,
    tune_lqg,
)
from .modal import (
    MAX_RESONANCE_DAMPING,
    continuous_pole,
    modal_form,
    modal_h2_norms,
    mode_table,
)
from .subspace import IdentificationResult, n4sid
from .tracking import (
    Calibration,
    ModeEstimate,
    calibrate,
    damping_uncertainty,
    drift_score,
    frequency_uncertainty,
    track_modes,
)
from .types import BoolArray, ComplexArray, FloatArray, IntArray, ModalModel, Mode, StateSpaceModel

__all__ = [
    "DEFAULT_MAX_MATCH_COST",
    "MAX_RESONANCE_DAMPING",
    "BoolArray",
    "Calibration",
    "ComplexArray",
    "ControllerDesignError",
    "ControllerSections",
    "DimensionError",
    "FloatArray",
    "IdentificationError",
    "IdentificationResult",
    "IntArray",
    "KalmanGains",
    "KalmanObserver",
    "LoopComparison",
    "LqgController",
    "ModalModel",
    "Mode",
    "ModeComparison",
    "ModeDamping",
    "ModeEstimate",
    "ModeMatching",
    "ModePair",
    "ModelDocumentError",
    "NonRobustLoopError",
    "NotObservableError",
    "NotStabilizableError",
    "NumericalError",
    "ObservabilityReport",
    "ObserverError",
    "ObserverOutput",
    "StateSpaceModel",
    "TransferFunctionEstimate",
    "bode_matrix",
    "calibrate",
    "compare_loops",
    "continuous_pole",
    "controllability_gramian",
    "controller_document",
    "controller_sections",
    "cusum_arl",
    "cusum_threshold",
    "cusum_update",
    "damping_uncertainty",
    "drift_score",
    "frequency_uncertainty",
    "from_control",
    "glr_buffer_length",
    "glr_scan",
    "glr_table_threshold",
    "hankel_singular_values",
    "load_model_file",
    "lqg_regulator",
    "match_modes",
    "modal_assurance",
    "modal_form",
    "modal_h2_norms",
    "mode_table",
    "model_from_document",
    "model_to_document",
    "n4sid",
    "nis_bounds",
    "observability",
    "observability_gramian",
    "observer_system",
    "rate_threshold",
    "resample_controller",
    "spectral_radius",
    "steady_state_kalman",
    "summarize_model",
    "to_control",
    "track_modes",
    "transfer_function_estimate",
    "tune_lqg",
    "whiteness",
    "whiteness_bound",
]
