"""One model inside a session's pipeline: its observer state, what is tracked, what is shown.

:class:`ModelRuntime` is a model's streaming observer with its modal transform and the
resonances the pipeline tracks; :func:`shadowed_modes` says which resonances are not
tracked and why; :func:`static_entry` is the model's part of the pipeline's static info
(Hankel singular values, the Bode matrix and the modal one, the mode table).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from observer import (
    FloatArray,
    KalmanObserver,
    ModalModel,
    Mode,
    StateSpaceModel,
    bode_matrix,
    hankel_singular_values,
    modal_h2_norms,
)

from .buffers import Ring
from .wire import complex_parts

__all__ = ["SHADOW_RATIO", "ModelRuntime", "lists", "shadowed_modes", "static_entry"]


@dataclass
class ModelRuntime:
    """One model's observer state inside a pipeline."""

    model_id: str
    model: StateSpaceModel
    stream: KalmanObserver
    Tinv: FloatArray
    refs: tuple[Mode, ...]
    in_idx: list[int]
    out_idx: list[int]
    innovations: Ring
    last_track_s: dict[int, float] = field(default_factory=dict)
    #: refs position -> why the mode is not tracked (a pole its neighbour would take)
    not_tracked: dict[int, str] = field(default_factory=dict)


#: The tracker's search band (``observer.track_modes``' default ``band``).
_TRACK_BAND = 1.15

#: A resonance whose response to the model's inputs is below this share of a neighbour's
#: within the tracker's competition band is not tracked (see :func:`shadowed_modes`).
SHADOW_RATIO = 0.01


def shadowed_modes(modal: ModalModel, refs: Sequence[Mode]) -> dict[int, str]:
    """Resonances a neighbour outshines in the model's own response to its inputs.

    Each mode's share of the input-to-output response is the H2 norm of its modal block
    (:func:`observer.modal_h2_norms`). A pole pair
    whose share is below :data:`SHADOW_RATIO` of a neighbour's within the tracker's
    competition band (``f / 1.15^2 .. f 1.15^2``) is noise dynamics or a mode the actuators
    do not reach: the demo model's 0.0407 Hz pair between IP-z and IP-x (0.3 % of their
    response, the noise model's coloured ground motion) took their poles in outputs-only
    windows and raised 2 false alarms in 4 h. It is not tracked, nor does it compete for
    the neighbours' poles. Returns refs position -> the reason shown on its row.
    """
    if modal.model.n_inputs == 0 or not np.any(modal.model.B):
        return {}
    norms = modal_h2_norms(modal)
    h2 = [float(norms[r.index]) for r in refs]
    out = {}
    band2 = _TRACK_BAND**2
    for k, r in enumerate(refs):
        if not math.isfinite(h2[k]):
            continue
        near = [
            (h2[j], refs[j])
            for j in range(len(refs))
            if j != k
            and math.isfinite(h2[j])
            and r.frequency_hz / band2 < refs[j].frequency_hz < r.frequency_hz * band2
        ]
        if not near:
            continue
        top, nb = max(near, key=lambda x: x[0])
        if h2[k] < SHADOW_RATIO * top:
            out[k] = (
                f"its response to the actuators is {100 * h2[k] / top:.2g} % of mode "
                f"{nb.index}'s at {nb.frequency_hz:.4g} Hz beside it: noise dynamics or a mode "
                "the drives do not reach, whose pole the neighbour would take"
            )
    return out


def lists(H: NDArray[np.complex128]) -> list[Any]:
    """``[re, im]`` nested lists, rounded as every response on the wire (``wire.DIGITS``)."""
    return list(complex_parts(H))


def static_entry(rt: ModelRuntime, fs: float) -> dict[str, Any]:
    """Return a model's entry of the pipeline's info: HSV, Bode and modal Bode, mode table."""
    m = rt.model
    f_hi = 0.45 * fs
    freq = np.logspace(math.log10(max(1e-3, f_hi / 2000)), math.log10(f_hi), 120)
    H = lists(bode_matrix(m, freq))
    # the paper's Fig. 6: from each input to each estimated modal state
    Hm = lists(bode_matrix(m, freq, modal_states=True))
    return {
        "model": rt.model_id,
        "hsv": hankel_singular_values(m).tolist(),
        "freq_hz": freq.tolist(),
        "inputs": list(m.input_names),
        "outputs": list(m.output_names),
        "H": H,
        "H_modal": Hm,
        "modes": [
            {
                "index": r.index,
                "frequency_hz": r.frequency_hz,
                "damping_ratio": r.damping_ratio,
                "not_tracked": rt.not_tracked.get(k),
            }
            for k, r in enumerate(rt.refs)
        ],
    }
