"""The server's one door to :mod:`observer` and :mod:`recordings`.

Other engineers write those packages at the same time as this one; the names agreed in the
design are looked up here at call time, so the server runs (with small stand-ins, marked
below) before a piece lands and picks up the real one as soon as it does. Nothing else in
``server`` calls ``observer``/``recordings`` functions that are not yet guaranteed to exist.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

import observer
import recordings
from observer import DimensionError, NotObservableError, NumericalError, StateSpaceModel

__all__ = [
    "RECORDING_ERRORS",
    "KalmanStream",
    "ModeRef",
    "api",
    "has",
    "kalman_stream",
    "modal_transform",
    "mode_refs",
    "model_from_document",
    "model_summary",
    "model_to_document",
]

FloatArray = NDArray[np.float64]


def has(module: Any, name: str) -> bool:
    """Return True when ``module`` already exports ``name``."""
    return getattr(module, name, None) is not None


def api(module: Any, name: str) -> Any:
    """Return ``module.name`` or raise a ServiceError saying the feature has not landed."""
    from .errors import ConflictError

    fn = getattr(module, name, None)
    if fn is None:
        raise ConflictError(f"{module.__name__}.{name} is not available in this build yet")
    return fn


def _recording_errors() -> tuple[type[BaseException], ...]:
    err = getattr(recordings, "RecordingError", None)
    return (err,) if isinstance(err, type) else ()


RECORDING_ERRORS = _recording_errors()


# ------------------------------------------------------------------ model documents
_DOC_KEYS = ("A", "B", "C", "D")


def model_from_document(doc: dict[str, Any]) -> StateSpaceModel:
    """Build a model from a CONTRACT-section-2 document (``observer.model_from_document``)."""
    if has(observer, "model_from_document"):
        model: StateSpaceModel = observer.model_from_document(doc)  # type: ignore[attr-defined,unused-ignore]
        return model
    # Stand-in until observer.document lands.
    missing = [k for k in (*_DOC_KEYS, "sample_rate_hz") if k not in doc]
    if missing:
        raise DimensionError(f"model document lacks {', '.join(missing)}")
    fs = doc["sample_rate_hz"]
    if not isinstance(fs, int | float) or not math.isfinite(fs) or fs <= 0:
        raise DimensionError(f"sample_rate_hz must be a positive number, got {fs!r}")
    K = doc.get("K")
    R = doc.get("noise_covariance")
    m0 = StateSpaceModel(A=doc["A"], B=doc["B"], C=doc["C"], D=doc["D"], dt_s=1.0 / fs)
    if K is None:
        if "process_noise" in doc and "measurement_noise" in doc:
            K, R = _dare_gain(m0, doc["process_noise"], doc["measurement_noise"])
        else:
            raise DimensionError(
                "model document has neither K and noise_covariance nor process_noise and "
                "measurement_noise; give one pair"
            )
    return StateSpaceModel(
        A=m0.A,
        B=m0.B,
        C=m0.C,
        D=m0.D,
        dt_s=m0.dt_s,
        K=K,
        noise_covariance=R,
        input_names=tuple(doc.get("inputs") or ()),
        output_names=tuple(doc.get("outputs") or ()),
        name=str(doc.get("name") or ""),
        metadata={"suspension": str(doc.get("suspension") or "")},
    )


def _dare_gain(model: StateSpaceModel, Q_: Any, R_: Any) -> tuple[FloatArray, FloatArray]:
    n, p = model.n_states, model.n_outputs
    Q = _matrix("process_noise", Q_, (n, n))
    R = _matrix("measurement_noise", R_, (p, p))
    try:
        P = scipy.linalg.solve_discrete_are(model.A.T, model.C.T, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise NumericalError(f"the Riccati equation has no stabilising solution: {exc}") from None
    S = model.C @ P @ model.C.T + R
    K = model.A @ P @ model.C.T @ np.linalg.inv(S)
    return np.asarray(K, dtype=np.float64), np.asarray((S + S.T) / 2, dtype=np.float64)


def _matrix(name: str, value: Any, shape: tuple[int, int]) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise DimensionError(f"{name} is not a numeric matrix") from None
    if arr.shape != shape:
        raise DimensionError(f"{name} has shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise DimensionError(f"{name} has non-finite entries")
    return arr


def model_to_document(model: StateSpaceModel, *, suspension: str) -> dict[str, Any]:
    """Return the CONTRACT-section-2 document of ``model``."""
    if has(observer, "model_to_document"):
        doc: dict[str, Any] = observer.model_to_document(model, suspension=suspension)  # type: ignore[attr-defined,unused-ignore]
        return doc

    def lst(a: FloatArray | None) -> Any:
        return None if a is None else np.asarray(a).tolist()

    return {
        "format": "modescope.model/1",
        "name": model.name,
        "suspension": suspension,
        "sample_rate_hz": model.sample_rate_hz,
        "inputs": list(model.input_names),
        "outputs": list(model.output_names),
        "A": lst(model.A),
        "B": lst(model.B),
        "C": lst(model.C),
        "D": lst(model.D),
        "K": lst(model.K),
        "noise_covariance": lst(model.noise_covariance),
    }


# ------------------------------------------------------------------ modes and summary
@dataclass(frozen=True)
class ModeRef:
    """A mode's reference values and its modal-state indices."""

    index: int
    frequency_hz: float
    damping_ratio: float
    states: tuple[int, ...]
    shape: NDArray[np.complex128]


def modal_transform(model: StateSpaceModel) -> tuple[FloatArray, tuple[ModeRef, ...]]:
    """Return ``T`` (``x = T z``) of the real modal form and the mode table, by frequency."""
    if has(observer, "modal_form"):
        mm = observer.modal_form(model)  # type: ignore[attr-defined,unused-ignore]
        refs = tuple(
            ModeRef(
                int(md.index),
                float(md.frequency_hz),
                float(md.damping_ratio),
                tuple(md.states),
                np.asarray(md.shape, dtype=np.complex128),
            )
            for md in mm.modes
        )
        return np.asarray(mm.T, dtype=np.float64), refs
    # Stand-in until observer.modal lands: eigenvectors, a [Re v, Im v] pair per complex pole.
    z, V = np.linalg.eig(model.A)
    s = np.log(z.astype(np.complex128)) / model.dt_s
    freq = np.abs(s) / (2 * np.pi)
    order = np.argsort(freq, kind="stable")
    cols: list[NDArray[Any]] = []
    refs_l: list[ModeRef] = []
    for i in order:
        if z[i].imag < -1e-12:
            continue
        k = len(cols)
        if abs(z[i].imag) <= 1e-12:
            cols.append(V[:, i].real)
            states: tuple[int, ...] = (k,)
        else:
            cols.extend([V[:, i].real, V[:, i].imag])
            states = (k, k + 1)
        wn = abs(s[i])
        zeta = float(-s[i].real / wn) if wn > 0 else 1.0
        shape = (model.C @ V[:, i]).astype(np.complex128)
        refs_l.append(ModeRef(len(refs_l), float(freq[i]), zeta, states, shape))
    T = np.column_stack(cols).astype(np.float64)
    return T, tuple(refs_l)


def mode_refs(model: StateSpaceModel) -> tuple[ModeRef, ...]:
    """Return the model's modes, sorted by frequency."""
    return modal_transform(model)[1]


def _hsv(model: StateSpaceModel) -> FloatArray:
    if has(observer, "hankel_singular_values"):
        return np.asarray(observer.hankel_singular_values(model), dtype=np.float64)  # type: ignore[attr-defined,unused-ignore]
    Wc = scipy.linalg.solve_discrete_lyapunov(model.A, model.B @ model.B.T)
    Wo = scipy.linalg.solve_discrete_lyapunov(model.A.T, model.C.T @ model.C)
    ev = np.linalg.eigvals(Wc @ Wo)
    return np.sort(np.sqrt(np.abs(ev.real)))[::-1].astype(np.float64)


def model_summary(model: StateSpaceModel) -> dict[str, Any]:
    """Validate a model for observing and return its summary (CONTRACT section 2).

    Raises
    ------
    observer.DimensionError
        On an unstable model (a pole on or outside the unit circle).
    observer.NotObservableError
        When the outputs do not see every state.
    """
    rho = float(np.max(np.abs(np.linalg.eigvals(model.A)))) if model.n_states else 0.0
    if not rho < 1.0:
        raise DimensionError(
            f"the model is unstable: its largest pole has magnitude {rho:.6g} (must be below 1)"
        )
    if has(observer, "summarize_model"):
        summary: dict[str, Any] = dict(observer.summarize_model(model))  # type: ignore[attr-defined,unused-ignore]
        if summary.get("observable") is False:
            raise NotObservableError("the model is not observable from its outputs")
        return summary
    Wo = scipy.linalg.solve_discrete_lyapunov(model.A.T, model.C.T @ model.C)
    ev = np.linalg.eigvalsh((Wo + Wo.T) / 2)
    cond = float(ev.max() / ev.min()) if ev.min() > 0 else math.inf
    if not cond < 1e14:
        raise NotObservableError(
            f"the model is not observable from its outputs (gramian condition number {cond:.3g})"
        )
    return {
        "order": model.n_states,
        "inputs": list(model.input_names),
        "outputs": list(model.output_names),
        "sample_rate_hz": model.sample_rate_hz,
        "modes": [
            {"index": r.index, "frequency_hz": r.frequency_hz, "damping_ratio": r.damping_ratio}
            for r in mode_refs(model)
        ],
        "hankel_singular_values": _hsv(model).tolist(),
        "observable": True,
        "observability_condition_number": cond,
        "stable": True,
        "spectral_radius": rho,
    }


def hankel_singular_values(model: StateSpaceModel) -> FloatArray:
    """Hankel singular values, largest first."""
    return _hsv(model)


# ------------------------------------------------------------------ streaming observer
class KalmanStream:
    """Streaming steady-state predictor; ``update`` carries the state between blocks.

    Uses ``observer.KalmanObserver`` when it exists; the stand-in runs the predictor
    ``x[k+1] = A x + B u + K (y - C x - D u)`` directly.
    """

    def __init__(self, model: StateSpaceModel) -> None:
        self.model = model
        self._real: Any = None
        if has(observer, "KalmanObserver"):
            self._real = observer.KalmanObserver(model)  # type: ignore[attr-defined,unused-ignore]
        self._x = np.zeros(model.n_states)
        K = model.K if model.K is not None else np.zeros((model.n_states, model.n_outputs))
        self._K = K
        R = model.noise_covariance
        self._Rinv = np.linalg.inv(R) if R is not None else np.eye(model.n_outputs)

    def update(self, u: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Return ``states (n, N)``, ``innovations (p, N)``, ``nis (N,)`` of one block."""
        if self._real is not None:
            out = self._real.update(u, y)
            return (
                np.asarray(out.states, dtype=np.float64),
                np.asarray(out.innovations, dtype=np.float64),
                np.asarray(out.nis, dtype=np.float64),
            )
        m = self.model
        N = y.shape[1]
        Ak = m.A - self._K @ m.C
        Bu = m.B - self._K @ m.D
        drive = Bu @ u + self._K @ y
        X = np.empty((m.n_states, N))
        x = self._x
        for k in range(N):
            X[:, k] = x
            x = Ak @ x + drive[:, k]
        self._x = x
        E = y - m.C @ X - m.D @ u
        nis = np.einsum("ik,ij,jk->k", E, self._Rinv, E)
        return X, E, nis

    def reset(self) -> None:
        """Start again from a zero state (after a seek)."""
        self._x = np.zeros(self.model.n_states)
        if has(observer, "KalmanObserver"):
            self._real = observer.KalmanObserver(self.model)  # type: ignore[attr-defined,unused-ignore]


def kalman_stream(model: StateSpaceModel) -> KalmanStream:
    """Return a fresh streaming observer for ``model``."""
    return KalmanStream(model)


ProgressFn = Callable[[float], None]
