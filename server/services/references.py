"""diaggui (DTT XML) transfer-function references of a suspension, and model comparison.

A reference is what someone measured by hand with diaggui: transfer functions B/A from an
excitation channel A to response channels B, each with its coherence when the file holds
it. Uploads are read with the ``dttxml`` package (imported only when a file is read) and
stored like models, one ``<id>.json`` under ``data_dir/references``, written atomically.

Channels are named as in the file; a detector channel the suspension's channel map names
(the built-in pattern, :func:`recordings.importers.channel_map_from_pattern`, or the
``channels`` TOML of the upload) is given its contract signal name (``xLvdt``), so a
reference cell ``(output, input)`` lines up with a model's Bode matrix cell.
"""

from __future__ import annotations

import builtins
import json
import math
import tempfile
import threading
import uuid
import warnings
from pathlib import Path
from typing import Any

import numpy as np

import observer
from observer import StateSpaceModel
from recordings import channel_map_from_pattern, parse_channel_map

from .errors import InvalidInputError, NotFoundError, UnsupportedMediaError
from .storage import atomic_write_bytes, stored_summaries

__all__ = [
    "COHERENCE_THRESHOLD",
    "ReferenceStore",
    "check_reference",
    "compare_model",
    "read_dtt",
]

#: Points of a reference whose coherence is below this are outside the coherent band
#: and not scored. DTT's coherence is the magnitude-squared coherence, 0..1.
COHERENCE_THRESHOLD = 0.9


def _finite(values: np.ndarray) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in values.tolist()]


def read_dtt(data: bytes, filename: str, *, signals: dict[str, str]) -> list[dict[str, Any]]:
    """Read the transfer functions of a DTT XML file.

    Parameters
    ----------
    data : bytes
        The file's content.
    filename : str
        Its name, for the messages.
    signals : dict of str to str
        Detector channel to contract signal; channels not in it keep their own name.

    Returns
    -------
    list of dict
        One per transfer function B/A: ``output`` (B), ``input`` (A), ``channel_output``,
        ``channel_input``, ``freq_hz``, ``re``, ``im`` and ``coherence`` (a list, or
        ``None`` when the file has no coherence for the pair).

    Raises
    ------
    InvalidInputError
        When the file is not DTT XML or holds no transfer function.
    """
    with warnings.catch_warnings():
        # dttxml's dependency `declarative` warns at import that it dropped Python 2
        warnings.simplefilter("ignore", DeprecationWarning)
        import dttxml  # the optional `frames` extra; read only when a reference is uploaded

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "reference.xml"
        path.write_bytes(data)
        try:
            access = dttxml.DiagAccess(str(path))
        except Exception as exc:  # the parser raises what ElementTree and numpy raise
            raise InvalidInputError(
                f"{filename} is not a diaggui (DTT) XML file: {type(exc).__name__}: {exc}"
            ) from None
    results = access.results
    cells: list[dict[str, Any]] = []
    for chn_a, tf in dict(results.get("TF", {})).items():
        freq = np.asarray(tf.FHz, dtype=float).reshape(-1)
        xfer = np.asarray(tf.xfer, dtype=complex)
        coh_block = dict(results.get("COH", {})).get(chn_a)
        for chn_b, row in zip(tf.channelB, xfer, strict=False):
            h = np.asarray(row).reshape(-1)[: freq.size]
            coherence = None
            if coh_block is not None and chn_b in coh_block.channelB_inv:
                c = np.asarray(coh_block.coherence[coh_block.channelB_inv[chn_b]], dtype=float)
                coherence = _finite(c.reshape(-1)[: freq.size])
            cells.append(
                {
                    "output": signals.get(str(chn_b), str(chn_b)),
                    "input": signals.get(str(chn_a), str(chn_a)),
                    "channel_output": str(chn_b),
                    "channel_input": str(chn_a),
                    "freq_hz": _finite(freq),
                    "re": _finite(h.real),
                    "im": _finite(h.imag),
                    "coherence": coherence,
                }
            )
    if not cells:
        raise InvalidInputError(
            f"{filename} holds no transfer function (diaggui results of type TF); "
            "save the measurement with its transfer functions"
        )
    return cells


def _signal_names(suspension: str, channels_toml: str | None) -> dict[str, str]:
    text = (channels_toml or "").strip()
    if text:
        cmap = parse_channel_map(text, where="the form field 'channels'")
    else:
        cmap = channel_map_from_pattern(suspension, accelerometers=True)
    return {channel: signal for signal, channel in cmap.items()}


def _check_channels(
    cells: builtins.list[dict[str, Any]],
    filename: str,
    suspension: str,
    signals: dict[str, str],
    *,
    custom: bool,
) -> None:
    """Refuse a file none of whose channels is a channel of the suspension's map.

    Such a file is a measurement of another suspension (or of channels the map does not
    name): stored, it would line up with no model of ``suspension``.
    """
    channels = {c["channel_input"] for c in cells} | {c["channel_output"] for c in cells}
    if channels & set(signals):
        return
    where = "the form field 'channels'" if custom else f"the built-in pattern for {suspension}"
    example = next(iter(sorted(signals)), "")
    raise InvalidInputError(
        f"none of the channels of {filename} ({', '.join(sorted(channels))}) is a channel "
        f"of suspension {suspension} in {where} (e.g. {example}); upload it as a reference "
        "of the suspension it measured, or give its channel map in 'channels'"
    )


def check_reference(
    model_suspension: str, model: StateSpaceModel, reference: dict[str, Any]
) -> builtins.list[str]:
    """Check that a reference belongs with a model before they are compared.

    Parameters
    ----------
    model_suspension : str
        The model's suspension (``""`` when its document names none).
    model : StateSpaceModel
        The model.
    reference : dict
        A stored reference (``ReferenceStore.get``).

    Returns
    -------
    list of str
        Sentences flagging what the comparison leaves out: a model without a suspension,
        channels of the file no signal of the suspension names, cells the model lacks.

    Raises
    ------
    InvalidInputError
        When the reference is of another suspension than the model.
    """
    summary = reference["summary"]
    ref_sus = str(summary.get("suspension", ""))
    notes: builtins.list[str] = []
    if model_suspension and ref_sus and model_suspension != ref_sus:
        raise InvalidInputError(
            f"reference {summary['id']} ({summary['name']}) was measured on suspension "
            f"{ref_sus}, the model is of suspension {model_suspension}: compare a model "
            "with a reference of its own suspension"
        )
    if not model_suspension:
        notes.append(
            f"the model names no suspension: not checked against the reference's {ref_sus}"
        )
    unmapped = summary.get("unmapped_channels") or []
    if unmapped:
        notes.append(
            f"channels {', '.join(unmapped)} of the reference are not channels of "
            f"suspension {ref_sus}: their cells are not compared"
        )
    outputs, inputs = set(model.output_names), set(model.input_names)
    missing = [
        f"{c['output']}/{c['input']}"
        for c in reference["cells"]
        if c["output"] not in outputs or c["input"] not in inputs
    ]
    if missing:
        notes.append(f"reference cells {', '.join(missing)} are not cells of the model")
    return notes


class ReferenceStore:
    """References on disk, one ``<id>.json`` each (summary and cells)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()

    def add_upload(
        self, data: bytes, filename: str, *, suspension: str, channels_toml: str | None = None
    ) -> dict[str, Any]:
        """Read a DTT XML upload and store it as a reference of ``suspension``.

        Raises
        ------
        UnsupportedMediaError
            For a file that is not ``.xml``.
        InvalidInputError, recordings.RecordingError
            For a missing suspension, a bad channel map, a file that is not DTT XML or
            holds no transfer function; nothing is stored then.
        """
        if not filename.lower().endswith(".xml"):
            raise UnsupportedMediaError(f"{filename!r} is not a diaggui (DTT) XML file (.xml)")
        sus = suspension.strip()
        if not sus:
            raise InvalidInputError("a reference needs the form field 'suspension' (e.g. WE)")
        signals = _signal_names(sus, channels_toml)
        cells = read_dtt(data, filename, signals=signals)
        _check_channels(cells, filename, sus, signals, custom=bool((channels_toml or "").strip()))
        rid = uuid.uuid4().hex[:12]
        summary = {
            "id": rid,
            "name": filename,
            "suspension": sus,
            "cells": [
                {
                    "output": c["output"],
                    "input": c["input"],
                    "n_freq": len(c["freq_hz"]),
                    "has_coherence": c["coherence"] is not None,
                }
                for c in cells
            ],
            "unmapped_channels": sorted(
                {c["channel_input"] for c in cells if c["channel_input"] not in signals}
                | {c["channel_output"] for c in cells if c["channel_output"] not in signals}
            ),
        }
        payload = json.dumps({"summary": summary, "cells": cells}).encode()
        with self._lock:
            atomic_write_bytes(self.root / f"{rid}.json", payload)
        return summary

    def _path(self, rid: str) -> Path:
        if not rid.isalnum():
            raise NotFoundError(f"no reference with id {rid!r}")
        return self.root / f"{rid}.json"

    def get(self, rid: str) -> dict[str, Any]:
        """Return ``{"summary", "cells"}`` of reference ``rid``; NotFoundError when unknown."""
        path = self._path(rid)
        if not path.is_file():
            raise NotFoundError(f"no reference with id {rid!r}")
        stored: dict[str, Any] = json.loads(path.read_bytes())
        return stored

    def list(self) -> builtins.list[dict[str, Any]]:
        """Summaries of every stored reference, oldest first."""
        return stored_summaries(self.root)

    def delete(self, rid: str) -> None:
        """Remove a reference; NotFoundError when unknown."""
        path = self._path(rid)
        with self._lock:
            if not path.is_file():
                raise NotFoundError(f"no reference with id {rid!r}")
            path.unlink()


def _as_array(values: builtins.list[float | None]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def compare_model(
    model: StateSpaceModel, reference: dict[str, Any], *, threshold: float = COHERENCE_THRESHOLD
) -> builtins.list[dict[str, Any]]:
    """Score a model against a reference, per cell ``(output, input)`` both have.

    Over the coherent band of a cell, the reference's frequencies with ``0 < f <
    Nyquist`` of the model, a finite non-zero reference and coherence ``>= threshold``
    (every point when the file has no coherence), with weights ``w`` = coherence (1
    without it):

    - ``magnitude_error_db`` = sqrt(sum w (20 log10 |H_model / H_ref|)^2 / sum w), the
      weighted RMS log-magnitude error, dB;
    - ``phase_error_deg`` = sqrt(sum w angle(H_model / H_ref)^2 / sum w), the weighted
      RMS phase error, degrees, the angle wrapped to (-180, 180];

    with ``H_model`` from :func:`observer.bode_matrix`.

    Parameters
    ----------
    model : StateSpaceModel
        The model.
    reference : dict
        A stored reference (``ReferenceStore.get``).
    threshold : float
        Coherence threshold of the band.

    Returns
    -------
    list of dict
        Per matched cell: ``output``, ``input``, ``n_freq`` (points scored), ``f_min_hz``,
        ``f_max_hz`` (the band), ``magnitude_error_db``, ``phase_error_deg``,
        ``coherence`` (whether the file gave it).

    Raises
    ------
    InvalidInputError
        When no cell of the reference is a cell of the model, or a matched cell has no
        point in its coherent band.
    """
    outputs, inputs = list(model.output_names), list(model.input_names)
    nyquist = model.sample_rate_hz / 2
    scores = []
    for cell in reference["cells"]:
        if cell["output"] not in outputs or cell["input"] not in inputs:
            continue
        f = _as_array(cell["freq_hz"])
        h_ref = _as_array(cell["re"]) + 1j * _as_array(cell["im"])
        coh = None if cell["coherence"] is None else _as_array(cell["coherence"])
        keep = np.isfinite(f) & (f > 0) & (f < nyquist) & np.isfinite(h_ref) & (h_ref != 0)
        if coh is not None:
            keep &= np.isfinite(coh) & (coh >= threshold)
        where = f"reference cell {cell['output']}/{cell['input']}"
        if not keep.any():
            raise InvalidInputError(
                f"{where} has no point in its coherent band (0 < f < {nyquist:g} Hz, "
                f"coherence >= {threshold:g})"
            )
        fk = f[keep]
        h_model = np.asarray(observer.bode_matrix(model, fk))[
            outputs.index(cell["output"]), inputs.index(cell["input"])
        ]
        ratio = h_model / h_ref[keep]
        w = np.ones(fk.size) if coh is None else coh[keep]
        mag_db = 20 * np.log10(np.abs(ratio))
        phase = np.degrees(np.angle(ratio))
        scores.append(
            {
                "output": cell["output"],
                "input": cell["input"],
                "n_freq": int(fk.size),
                "f_min_hz": float(fk.min()),
                "f_max_hz": float(fk.max()),
                "magnitude_error_db": float(np.sqrt(np.sum(w * mag_db**2) / np.sum(w))),
                "phase_error_deg": float(np.sqrt(np.sum(w * phase**2) / np.sum(w))),
                "coherence": coh is not None,
            }
        )
    if not scores:
        raise InvalidInputError(
            f"no cell of reference {reference['summary']['id']} is a cell of the model "
            f"(outputs {', '.join(outputs)}; inputs {', '.join(inputs)})"
        )
    return scores
