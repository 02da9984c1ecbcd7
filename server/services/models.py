"""The model store: validated observer models on disk under ``data_dir/models``.

One JSON file per model (``<id>.json`` holding the document and its summary), written
atomically; a failed upload raises before anything is written, so nothing stored is lost.
"""

from __future__ import annotations

import builtins
import json
import math
import threading
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import observer
from observer import StateSpaceModel

from .errors import InvalidInputError, LimitError, NotFoundError, UnsupportedMediaError
from .storage import atomic_write_bytes, stored_summaries
from .wire import complex_parts

__all__ = [
    "MAX_RESPONSE_POINTS",
    "ModelStore",
    "StoredModel",
    "frequency_grid",
    "model_response",
    "parse_document",
    "parse_json_upload",
    "parse_upload",
    "validated_summary",
]

#: Upper bound on the frequencies of one ``/api/models/{id}/response`` answer.
MAX_RESPONSE_POINTS = 2000
#: Default number of frequencies (log-spaced) of that answer.
DEFAULT_RESPONSE_POINTS = 160


@dataclass(frozen=True)
class StoredModel:
    """A model in the store: its id, document, summary and the model object."""

    id: str
    document: dict[str, Any]
    summary: dict[str, Any]
    model: StateSpaceModel


def _finite_json(value: Any) -> Any:
    """Replace NaN/inf with None so the stored JSON is strict."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_json(v) for v in value]
    if isinstance(value, np.generic):
        return _finite_json(value.item())
    if isinstance(value, np.ndarray):
        return _finite_json(value.tolist())
    return value


def parse_upload(data: bytes, filename: str) -> tuple[StateSpaceModel, dict[str, Any]]:
    """Turn uploaded bytes into a model; also return the fields a JSON document carried.

    Every format goes through :func:`observer.load_model_file` (one reader, one set of
    required keys: CONTRACT section 2).

    Raises
    ------
    UnsupportedMediaError
        For a file that is not ``.json``, ``.mat`` or ``.npz``.
    InvalidInputError, observer.ObserverError
        For content that does not describe a valid model.
    """
    name = filename.lower()
    if not name.endswith((".json", ".mat", ".npz")):
        raise UnsupportedMediaError(
            f"{filename!r} is not a model file: upload a .json document, a MATLAB .mat or an .npz"
        )
    if name.endswith(".json"):
        try:
            doc = json.loads(data)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise InvalidInputError(f"{filename} is not valid JSON: {exc}") from None
        return parse_json_upload(doc)
    return observer.load_model_file(data, filename), {}


#: What a ``GET /api/models/{id}`` summary carries that the document does not: kept when
#: the answer is uploaded again, so the model comes back with how it was identified.
_IDENTIFICATION_KEYS = ("singular_values", "order_reason", "identified_from")


def parse_document(doc: Any) -> StateSpaceModel:
    """Validate a model document (a dict) and return the model."""
    if not isinstance(doc, dict):
        raise InvalidInputError(f"a model document must be a JSON object, got {type(doc).__name__}")
    return observer.model_from_document(doc)


def parse_json_upload(doc: Any) -> tuple[StateSpaceModel, dict[str, Any]]:
    """Validate a JSON upload; return the model and the fields the store keeps beside it.

    The upload is a model document (CONTRACT section 2) or what ``GET /api/models/{id}``
    answers (``{"id", "document", "summary"}``): a download uploads again as it is. From
    that answer the identification fields of its summary are kept (the singular values the
    order was chosen from, the reason, the recordings); the rest of the summary is
    computed again from the document, never trusted.

    Raises
    ------
    InvalidInputError
        When the upload is not a JSON object, or its ``document`` or ``summary`` is not one.
    observer.ObserverError
        For a document that does not describe a valid model.
    """
    if not isinstance(doc, dict):
        raise InvalidInputError(f"a model document must be a JSON object, got {type(doc).__name__}")
    extra: dict[str, Any] = {}
    if "document" in doc and "A" not in doc:
        inner, summary = doc["document"], doc.get("summary") or {}
        if not isinstance(inner, dict):
            raise InvalidInputError(
                f"document must be a model document (a JSON object), got {type(inner).__name__}"
            )
        if not isinstance(summary, dict):
            raise InvalidInputError(f"summary must be a JSON object, got {type(summary).__name__}")
        extra = {k: summary[k] for k in _IDENTIFICATION_KEYS if summary.get(k) is not None}
        doc = inner
    return parse_document(doc), {**extra, **doc}


def validated_summary(model: StateSpaceModel) -> dict[str, Any]:
    """Return :func:`observer.summarize_model`, refusing a model no observer can run.

    Raises
    ------
    observer.DimensionError
        On an unstable model (a pole on or outside the unit circle).
    observer.NotObservableError
        When the outputs do not see every state.
    """
    rho = observer.spectral_radius(model)
    if not rho < 1.0:
        raise observer.DimensionError(
            f"the model is unstable: its largest pole has magnitude {rho:.6g} (must be below 1)"
        )
    summary = observer.summarize_model(model)
    if not summary["observable"]:
        raise observer.NotObservableError("the model is not observable from its outputs")
    return summary


class ModelStore:
    """Models on disk, one ``<id>.json`` each, with a cache of parsed models."""

    def __init__(self, root: Path, *, max_order: int) -> None:
        self.root = root
        self.max_order = max_order
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._cache: dict[str, StoredModel] = {}

    def add(
        self,
        model: StateSpaceModel,
        *,
        suspension: str = "",
        extra: dict[str, Any] | None = None,
        model_id: str | None = None,
    ) -> StoredModel:
        """Validate, summarise and store ``model``; return the stored entry."""
        if model.n_states > self.max_order:
            raise LimitError(
                f"the model has order {model.n_states}, above this server's limit of "
                f"{self.max_order} (MODESCOPE_MAX_MODEL_ORDER)"
            )
        if model.K is None or model.noise_covariance is None:
            raise InvalidInputError(
                "the model has no Kalman gain K and noise_covariance; give them, or "
                "process_noise and measurement_noise"
            )
        summary = validated_summary(model)
        extra = extra or {}
        suspension = str(
            extra.get("suspension") or suspension or model.metadata.get("suspension") or ""
        )
        doc = observer.model_to_document(model, suspension=suspension)
        if extra.get("name"):
            doc["name"] = str(extra["name"])
        mid = model_id or uuid.uuid4().hex[:12]
        ident = {k: extra[k] for k in _IDENTIFICATION_KEYS if k in extra}
        summary = _finite_json(
            {**summary, **ident, "id": mid, "name": doc.get("name", ""), "suspension": suspension}
        )
        payload = json.dumps({"document": _finite_json(doc), "summary": summary}).encode()
        with self._lock:
            atomic_write_bytes(self.root / f"{mid}.json", payload)
            entry = StoredModel(mid, doc, summary, model)
            self._cache[mid] = entry
        return entry

    def _path(self, model_id: str) -> Path:
        if not model_id.isalnum():
            raise NotFoundError(f"no model with id {model_id!r}")
        return self.root / f"{model_id}.json"

    def get(self, model_id: str) -> StoredModel:
        """Return the stored model ``model_id``; NotFoundError when unknown."""
        with self._lock:
            if model_id in self._cache:
                return self._cache[model_id]
        path = self._path(model_id)
        if not path.is_file():
            raise NotFoundError(f"no model with id {model_id!r}")
        stored = json.loads(path.read_bytes())
        doc = stored["document"]
        try:
            model = observer.model_from_document(doc)
        except (observer.ObserverError, ValueError) as exc:
            raise InvalidInputError(f"stored model {model_id} is damaged: {exc}") from None
        entry = StoredModel(model_id, doc, stored["summary"], model)
        with self._lock:
            self._cache[model_id] = entry
        return entry

    def list(self) -> builtins.list[dict[str, Any]]:
        """Summaries of every stored model, oldest first."""
        return stored_summaries(self.root)

    def delete(self, model_id: str) -> None:
        """Remove a model; NotFoundError when unknown."""
        path = self._path(model_id)
        with self._lock:
            if not path.is_file():
                raise NotFoundError(f"no model with id {model_id!r}")
            path.unlink()
            self._cache.pop(model_id, None)

    def check_ids(self, ids: builtins.list[str]) -> builtins.list[StoredModel]:
        """Resolve a list of ids (NotFoundError names the first unknown one)."""
        return [self.get(i) for i in ids]


# ------------------------------------------------------------------ frequency responses
def frequency_grid(
    sample_rate_hz: float,
    *,
    f_min_hz: float | None = None,
    f_max_hz: float | None = None,
    n: int = DEFAULT_RESPONSE_POINTS,
) -> np.ndarray:
    """Log-spaced frequencies for a model's Bode plots, validated.

    Parameters
    ----------
    sample_rate_hz : float
        The model's sample rate; the grid stays at or below Nyquist, ``sample_rate_hz / 2``.
    f_min_hz, f_max_hz : float, optional
        Ends of the grid in Hz. Defaults: ``0.45 * sample_rate_hz`` (what the session's
        Bode frames use) and ``max(1e-3, f_max_hz / 2000)``.
    n : int
        Number of frequencies, 2 to :data:`MAX_RESPONSE_POINTS`.

    Returns
    -------
    freq_hz : (n,) array
        ``numpy.logspace`` from ``f_min_hz`` to ``f_max_hz``.

    Raises
    ------
    InvalidInputError
        Naming the parameter that is out of range, and the range.
    """
    nyquist = sample_rate_hz / 2
    if not 2 <= n <= MAX_RESPONSE_POINTS:
        raise InvalidInputError(f"n is {n}: ask for 2 to {MAX_RESPONSE_POINTS} frequencies")
    for name, value in (("f_min_hz", f_min_hz), ("f_max_hz", f_max_hz)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise InvalidInputError(
                f"{name} is {value}: it must be a positive finite frequency in Hz "
                "(the grid is logarithmic)"
            )
    hi = 0.45 * sample_rate_hz if f_max_hz is None else f_max_hz
    if hi > nyquist:
        raise InvalidInputError(
            f"f_max_hz is {hi:g} Hz, above this model's Nyquist frequency of {nyquist:g} Hz"
        )
    lo = max(1e-3, hi / 2000) if f_min_hz is None else f_min_hz
    if not lo < hi:
        raise InvalidInputError(f"f_min_hz ({lo:g} Hz) must be below f_max_hz ({hi:g} Hz)")
    return np.logspace(math.log10(lo), math.log10(hi), n)


def _rounded(H: np.ndarray) -> dict[str, Any]:
    re, im = complex_parts(H)
    return {"re": re, "im": im}


def model_response(model: StateSpaceModel, freq_hz: np.ndarray) -> dict[str, Any]:
    """Compute a model's own Bode matrix and the paper's Fig. 6.

    Parameters
    ----------
    model : StateSpaceModel
        A stored (stable, observable) model.
    freq_hz : (n_freq,) array
        Frequencies in Hz, e.g. from :func:`frequency_grid`.

    Returns
    -------
    dict
        ``freq_hz``; ``inputs``, ``outputs``; ``response`` ``{"re", "im"}`` of shape
        ``(n_outputs, n_inputs, n_freq)`` from :func:`observer.bode_matrix`;
        ``modal_response`` of shape ``(n_states, n_inputs, n_freq)``, from each input to
        each estimated modal state (``bode_matrix(..., modal_states=True)``); ``modes``
        (``index``, ``frequency_hz``, ``damping_ratio``, ``is_real``, ``states``: the rows
        of ``modal_response`` that belong to the mode). Numbers to ``wire.DIGITS``
        significant digits.

    Raises
    ------
    observer.ObserverError
        When a pole lies on an evaluation frequency or the modal form fails.
    """
    H = np.asarray(observer.bode_matrix(model, freq_hz))
    Hm = np.asarray(observer.bode_matrix(model, freq_hz, modal_states=True))
    modes = [
        {
            "index": int(md.index),
            "frequency_hz": float(md.frequency_hz),
            "damping_ratio": float(md.damping_ratio),
            "is_real": bool(md.is_real),
            "states": [int(i) for i in md.states],
        }
        for md in observer.modal_form(model).modes
    ]
    out: dict[str, Any] = _finite_json(
        {
            "freq_hz": [float(f) for f in freq_hz],
            "inputs": list(model.input_names),
            "outputs": list(model.output_names),
            "response": _rounded(H),
            "modal_response": _rounded(Hm),
            "modes": modes,
        }
    )
    return out
