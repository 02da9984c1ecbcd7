"""Readers of uploaded model files: MATLAB ``.mat`` (what ``idss`` exports) and ``.npz``.

Each returns the keys of a ``modescope.model/1`` document for
:func:`observer.document.model_from_document`, which checks them; these readers refuse
only what cannot become a document at all (a damaged file, a v7.3 MAT file, pickled or
non-numeric arrays), naming the variable.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from .errors import ModelDocumentError

__all__ = ["from_mat", "from_npz"]


def _mat_names(value: Any) -> list[str] | None:
    """Flatten a MATLAB char array or cell array of names from loadmat into strings."""
    arr = np.asarray(value)
    if arr.dtype.kind == "U":
        return [str(s).strip() for s in arr.ravel()]
    if arr.dtype == object:
        out: list[str] = []
        for item in arr.ravel():
            sub = _mat_names(item)
            if sub is None:
                return None
            out.extend(sub)
        return out
    return None


def from_mat(data: bytes) -> dict[str, Any]:
    import scipy.io

    try:
        mat = scipy.io.loadmat(io.BytesIO(data), squeeze_me=False, mat_dtype=True)  # type: ignore[arg-type]
    except NotImplementedError:
        raise ModelDocumentError(
            "MATLAB v7.3 (HDF5) files are not supported: save with save(..., '-v7')"
        ) from None
    except Exception as exc:  # scipy raises many types for damaged files
        raise ModelDocumentError(f"not a readable MATLAB .mat file: {exc}") from None
    missing = [k for k in ("A", "B", "C", "Ts") if k not in mat]
    if missing:
        raise ModelDocumentError(f"the .mat file lacks the variable(s) {', '.join(missing)}")
    ts = np.asarray(mat["Ts"], dtype=np.float64).ravel()
    if ts.size != 1 or not np.isfinite(ts[0]) or ts[0] <= 0:
        raise ModelDocumentError(
            f"Ts must be one positive sample period in seconds (a discrete idss), got {ts.tolist()}"
        )
    doc: dict[str, Any] = {"sample_rate_hz": 1.0 / float(ts[0])}  # format: the default
    for src, dst in (
        ("A", "A"),
        ("B", "B"),
        ("C", "C"),
        ("D", "D"),
        ("K", "K"),
        ("NoiseVariance", "noise_covariance"),
        ("process_noise", "process_noise"),
        ("measurement_noise", "measurement_noise"),
    ):
        if src in mat:
            arr = np.asarray(mat[src])
            if arr.dtype.kind not in "fiub":
                raise ModelDocumentError(f"{src} in the .mat file is not a numeric matrix")
            doc[dst] = np.atleast_2d(arr.astype(np.float64))
    if "K" in doc and "noise_covariance" not in doc and "C" in doc:
        # CONTRACT section 2 makes NoiseVariance optional in a .mat: an idss object whose
        # NoiseVariance was never set has MATLAB's default, the identity (idss reference
        # page, "NoiseVariance"), so the file means exactly that.
        doc["noise_covariance"] = np.eye(doc["C"].shape[0])
    for src, dst in (("InputName", "inputs"), ("OutputName", "outputs")):
        if src in mat:
            names = _mat_names(mat[src])
            if names is None:
                raise ModelDocumentError(f"{src} in the .mat file is not a list of names")
            doc[dst] = names
    for key in ("name", "suspension"):
        if key in mat:
            names = _mat_names(mat[key])
            if names:
                doc[key] = names[0]
    return doc


def from_npz(data: bytes) -> dict[str, Any]:
    try:
        npz = np.load(io.BytesIO(data), allow_pickle=False)
    except Exception as exc:
        raise ModelDocumentError(f"not a readable .npz file: {exc}") from None
    doc: dict[str, Any] = {}
    with npz:
        for key in npz.files:
            try:
                arr = npz[key]
            except ValueError as exc:
                raise ModelDocumentError(
                    f"{key} in the .npz file is a pickled object array, which is refused "
                    f"for safety ({exc}); store numbers and strings only"
                ) from None
            if arr.dtype.kind == "U":
                doc[key] = str(arr[()]) if arr.ndim == 0 else [str(s) for s in arr.ravel()]
            elif arr.dtype.kind in "fiub":
                doc[key] = arr.item() if arr.ndim == 0 else arr
            else:
                raise ModelDocumentError(
                    f"{key} in the .npz file has unsupported dtype {arr.dtype}"
                )
    return doc
