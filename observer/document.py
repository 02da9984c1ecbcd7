"""The observer model document (CONTRACT section 2), model files and model summaries.

Format ``modescope.model/1``: a JSON object with ``sample_rate_hz``, ``inputs``,
``outputs``, ``A``, ``B``, ``C``, ``D`` and either ``K`` + ``noise_covariance`` (what
subspace identification returns) or ``process_noise`` + ``measurement_noise`` (then the
steady-state gain comes from the DARE, :func:`observer.kalman.steady_state_kalman`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from . import _validation as check
from ._model_files import from_mat, from_npz
from .errors import DimensionError, ModelDocumentError, NumericalError
from .gramians import _hsv_of_stable, _observability, spectral_radius
from .kalman import steady_state_kalman
from .modal import modal_form
from .types import FloatArray, StateSpaceModel

__all__ = [
    "FORMAT",
    "MAX_SIGNALS",
    "MAX_STATES",
    "load_model_file",
    "model_from_document",
    "model_to_document",
    "summarize_model",
]

FORMAT = "modescope.model/1"
#: Largest accepted model order (a 400-state model already takes ~1 MB of JSON).
MAX_STATES = 400
#: Largest accepted number of inputs or outputs.
MAX_SIGNALS = 64


def _matrix_list(M: FloatArray) -> list[list[float]]:
    return [[float(v) for v in row] for row in M]


def model_to_document(
    model: StateSpaceModel, *, suspension: str, name: str | None = None
) -> dict[str, Any]:
    """Serialise a model as a ``modescope.model/1`` document.

    Parameters
    ----------
    model : StateSpaceModel
        A model carrying ``K`` and ``noise_covariance``.
    suspension : str
        Suspension name (``"WE"``).
    name : str, optional
        Document name; default the model's name.

    Returns
    -------
    dict
        JSON-ready (plain lists and floats; floats round-trip exactly through JSON).

    Raises
    ------
    ModelDocumentError
        When the model has no ``K`` or no ``noise_covariance``.
    """
    K, R = model.K, model.noise_covariance
    if K is None or R is None:
        missing = [k for k, v in (("K", K), ("noise_covariance", R)) if v is None]
        raise ModelDocumentError(
            f"the model has no {' and no '.join(missing)}: a model document needs both "
            "(compute them with steady_state_kalman)"
        )
    return {
        "format": FORMAT,
        "name": model.name if name is None else str(name),
        "suspension": str(suspension),
        "sample_rate_hz": model.sample_rate_hz,
        "inputs": list(model.input_names),
        "outputs": list(model.output_names),
        "A": _matrix_list(model.A),
        "B": _matrix_list(model.B),
        "C": _matrix_list(model.C),
        "D": _matrix_list(model.D),
        "K": _matrix_list(K),
        "noise_covariance": _matrix_list(R),
    }


def _names(doc: Mapping[str, Any], key: str, count: int) -> tuple[str, ...]:
    if key not in doc or doc[key] is None:
        return ()
    val = doc[key]
    if isinstance(val, str) or not isinstance(val, list | tuple):
        raise ModelDocumentError(f"{key} must be a list of signal names, got {type(val).__name__}")
    if not all(isinstance(s, str) and s for s in val):
        raise ModelDocumentError(f"{key} must hold non-empty strings")
    if len(val) != count:
        what = "columns of B" if key == "inputs" else "rows of C"
        raise ModelDocumentError(f"{key} has {len(val)} names but there are {count} {what}")
    if len(set(val)) != len(val):
        raise ModelDocumentError(f"{key} has duplicate names: {list(val)}")
    return tuple(val)


def _rows(doc: Mapping[str, Any], key: str) -> int:
    val = doc[key]
    try:
        return len(val)
    except TypeError:
        raise ModelDocumentError(f"{key} must be a matrix (a list of rows)") from None


def _check_header(doc: Mapping[str, Any]) -> tuple[float, bool]:
    """Check a document's form before its matrices; return its sample rate and gain kind.

    The kind is True for ``K`` with ``noise_covariance``, False for ``process_noise`` with
    ``measurement_noise``.
    """
    if not isinstance(doc, Mapping):
        raise ModelDocumentError(
            f"a model document must be a JSON object, got {type(doc).__name__}"
        )
    fmt = doc.get("format", FORMAT)
    if fmt != FORMAT:
        raise ModelDocumentError(f"format is {fmt!r}, expected {FORMAT!r}")
    missing = [k for k in ("sample_rate_hz", "A", "B", "C") if k not in doc or doc[k] is None]
    if missing:
        raise ModelDocumentError(f"the model document lacks {', '.join(missing)}")
    rate = doc["sample_rate_hz"]
    if isinstance(rate, bool) or not isinstance(rate, int | float | np.number):
        raise ModelDocumentError(f"sample_rate_hz must be a number, got {rate!r}")
    if not math.isfinite(float(rate)) or float(rate) <= 0:
        raise ModelDocumentError(f"sample_rate_hz must be a positive number of Hz, got {rate!r}")
    if _rows(doc, "A") > MAX_STATES:
        raise ModelDocumentError(f"A has {_rows(doc, 'A')} rows: at most {MAX_STATES} states")
    if _rows(doc, "C") > MAX_SIGNALS:
        raise ModelDocumentError(f"C has {_rows(doc, 'C')} rows: at most {MAX_SIGNALS} outputs")
    has_k = [k for k in ("K", "noise_covariance") if doc.get(k) is not None]
    has_q = [k for k in ("process_noise", "measurement_noise") if doc.get(k) is not None]
    if len(has_k) < 2 and len(has_q) < 2:
        given = has_k + has_q
        raise ModelDocumentError(
            "the model document needs K and noise_covariance, or process_noise and "
            "measurement_noise"
            + (f"; it has only {', '.join(given)}" if given else "; it has none of them")
        )
    return float(rate), len(has_k) == 2


def model_from_document(doc: Mapping[str, Any]) -> StateSpaceModel:
    """Build a model from a ``modescope.model/1`` document.

    Parameters
    ----------
    doc : mapping
        The document (parsed JSON, or arrays from a ``.mat`` / ``.npz`` file).

    Returns
    -------
    StateSpaceModel
        With ``K`` and ``noise_covariance`` (solved from the DARE when the document gives
        ``process_noise`` and ``measurement_noise``), ``dt_s = 1 / sample_rate_hz``,
        name from ``name`` and ``metadata["suspension"]``.

    Raises
    ------
    ModelDocumentError
        On a wrong ``format``, missing keys (named), names that do not match the
        matrices, an order above ``MAX_STATES``, an invalid sample rate, mis-shaped or
        non-finite matrices (message naming the matrix and the shapes).
    NotObservableError, NumericalError
        When the Riccati equation for ``process_noise``/``measurement_noise`` has no
        stabilising solution.
    """
    rate, identified = _check_header(doc)
    try:
        A = check.square("A", doc["A"])
        n = A.shape[0]
        B = check.matrix("B", doc["B"], (n, None))
        C = check.matrix("C", doc["C"], (None, n))
        m, p = B.shape[1], C.shape[0]
        if m > MAX_SIGNALS:
            raise ModelDocumentError(f"B has {m} columns: at most {MAX_SIGNALS} inputs")
        D = np.zeros((p, m)) if doc.get("D") is None else check.matrix("D", doc["D"], (p, m))
        ins = _names(doc, "inputs", m)
        outs = _names(doc, "outputs", p)
        name = doc.get("name") or ""
        suspension = doc.get("suspension")
        if not isinstance(name, str):
            raise ModelDocumentError(f"name must be a string, got {type(name).__name__}")
        if suspension is not None and not isinstance(suspension, str):
            raise ModelDocumentError("suspension must be a string")
        base = StateSpaceModel(
            A=A,
            B=B,
            C=C,
            D=D,
            dt_s=1.0 / float(rate),
            input_names=ins,
            output_names=outs,
            name=name,
            metadata={} if suspension is None else {"suspension": suspension},
        )
        if identified:
            K = check.matrix("K", doc["K"], (n, p))
            R = check.matrix("noise_covariance", doc["noise_covariance"], (p, p))
            source = "identified"
        else:
            gains = steady_state_kalman(
                base,
                process_noise=doc["process_noise"],
                measurement_noise=doc["measurement_noise"],
                cross_covariance=doc.get("cross_covariance"),
            )
            K, R, source = gains.predictor_gain, gains.innovation_covariance, "dare"
        return StateSpaceModel(
            A=A,
            B=B,
            C=C,
            D=D,
            dt_s=base.dt_s,
            K=K,
            noise_covariance=R,
            input_names=base.input_names,
            output_names=base.output_names,
            name=name,
            metadata={**base.metadata, "gain_source": source},
        )
    except DimensionError as exc:
        raise ModelDocumentError(str(exc)) from None


def load_model_file(data: bytes, filename: str) -> StateSpaceModel:
    """Load a model from an uploaded file.

    Parameters
    ----------
    data : bytes
        File content.
    filename : str
        Original name; its extension picks the reader: ``.json`` (a model document),
        ``.mat`` (MATLAB, variables ``A, B, C, D, K, Ts`` and optionally
        ``NoiseVariance``, ``InputName``, ``OutputName`` as ``idss`` exports them, names
        as char or cell arrays), ``.npz`` (the document's keys; loaded with pickling
        disabled).

    Returns
    -------
    StateSpaceModel

    Raises
    ------
    ModelDocumentError
        On an unknown extension, an unparsable file, a pickled array inside an ``.npz``,
        or any document error of :func:`model_from_document`.
    """
    ext = filename.lower().rsplit(".", 1)[-1] if "." in filename else ""
    if ext == "json":
        try:
            doc = json.loads(data)
        except (ValueError, UnicodeDecodeError) as exc:
            raise ModelDocumentError(f"{filename} is not valid JSON: {exc}") from None
    elif ext == "mat":
        doc = from_mat(data)
    elif ext == "npz":
        doc = from_npz(data)
    else:
        raise ModelDocumentError(
            f"unsupported model file type {('.' + ext) if ext else filename!r}: "
            "use .json, .mat or .npz"
        )
    return model_from_document(doc)


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def summarize_model(model: StateSpaceModel) -> dict[str, Any]:
    """JSON-ready summary of a model (what the server answers on upload).

    Parameters
    ----------
    model : StateSpaceModel

    Returns
    -------
    dict
        ``order``, ``n_inputs``, ``n_outputs``, ``inputs``, ``outputs``, ``name``,
        ``sample_rate_hz``, ``stable``, ``spectral_radius``, ``modes`` (each ``index``,
        ``frequency_hz``, ``damping_ratio``, ``is_real``), ``hankel_singular_values``
        (None when the model is not stable), ``observable``, ``detectable``,
        ``observability_condition_number`` (None when infinite), ``has_kalman_gain``,
        ``observer_spectral_radius`` (None without ``K``) and ``warnings`` (list of str).
        Never NaN or infinity.
    """
    warnings: list[str] = []
    rho = spectral_radius(model)
    stable = rho < 1.0
    modes: list[dict[str, Any]] = []
    try:
        modes = [
            {
                "index": md.index,
                "frequency_hz": _finite_or_none(md.frequency_hz),
                "damping_ratio": _finite_or_none(md.damping_ratio),
                "is_real": md.is_real,
            }
            for md in modal_form(model).modes
        ]
    except NumericalError as exc:
        warnings.append(f"no modal form: {exc}")
    hsv: list[float] | None = None
    if stable:
        try:
            hsv = [float(v) for v in _hsv_of_stable(model)]
        except NumericalError as exc:
            warnings.append(f"no Hankel singular values: {exc}")
    else:
        warnings.append(f"the model is not stable (spectral radius {rho:.6g})")
    rep = _observability(model, 1e-9)
    obs_rho: float | None = None
    if model.K is not None:
        obs_rho = (
            float(np.max(np.abs(np.linalg.eigvals(model.A - model.K @ model.C))))
            if model.n_states
            else 0.0
        )
        if obs_rho >= 1.0:
            warnings.append(f"A - K C is not stable (spectral radius {obs_rho:.6g})")
    if not rep.observable:
        warnings.append(f"{len(rep.unobservable_poles)} pole(s) are not observable")
    return {
        "name": model.name,
        "order": model.n_states,
        "n_inputs": model.n_inputs,
        "n_outputs": model.n_outputs,
        "inputs": list(model.input_names),
        "outputs": list(model.output_names),
        "sample_rate_hz": model.sample_rate_hz,
        "stable": bool(stable),
        "spectral_radius": rho,
        "modes": modes,
        "hankel_singular_values": hsv,
        "observable": bool(rep.observable),
        "detectable": bool(rep.detectable),
        "observability_condition_number": _finite_or_none(rep.condition_number),
        "has_kalman_gain": model.K is not None and model.noise_covariance is not None,
        "observer_spectral_radius": obs_rho,
        "warnings": warnings,
    }
