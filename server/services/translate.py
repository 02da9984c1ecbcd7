"""Pure translation of pipeline events (and the pipeline's static info) to websocket frames.

Nothing here publishes or keeps state: the session hands in what a frame needs (the
model's mode table, the latest estimates, a read-only view of its alarms) and gets the
message back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

from pydantic import BaseModel

from observer import nis_bounds, whiteness_bound

from ..messages import (
    BodeMessage,
    ComplexMatrix,
    HealthMessage,
    HsvMessage,
    ModeSample,
    ModesMessage,
    TrendMessage,
    TrendPoint,
)
from .events import BlockEvent, BodeEvent, TrackEvent
from .trends import Bin

__all__ = [
    "AlarmView",
    "Estimate",
    "Warmup",
    "bode_message",
    "estimate",
    "health_message",
    "modes_message",
    "static_frames",
    "trend_messages",
    "trend_points",
]


class AlarmView(Protocol):
    """What a ``modes`` frame reads from the session's alarms (AlarmEngine has it)."""

    def tracking_status(self, model: str, mode: int) -> tuple[bool, str | None]:
        """Return whether a mode is tracked and, when not, why."""

    def warming_up(self, model: str, mode: int) -> bool:
        """Return whether a mode has no tracked estimate yet in this pass."""

    def limits(
        self, model: str, mode: int, kind: str, reference: float
    ) -> dict[str, list[float]] | None:
        """Return the MINOR and MAJOR set limits, once calibrated."""


@dataclass(frozen=True)
class Estimate:
    """A mode's latest tracked estimate, as its row shows it."""

    frequency_hz: float
    frequency_sigma_hz: float
    damping_ratio: float
    damping_sigma: float
    drift_sigma: float | None
    method: str = ""
    reason: str = ""
    path: str = ""


@dataclass(frozen=True)
class Warmup:
    """Where the tracking windows started filling and how long until the first estimate."""

    fill_start_s: float
    warm_s: float


def estimate(ev: TrackEvent, reference_hz: float) -> Estimate:
    """Return the row values of a tracked estimate (its drift in its own sigmas)."""
    f, sig = ev.frequency_hz, ev.frequency_sigma_hz
    drift = (f - reference_hz) / sig if sig > 0 and math.isfinite(f) else None
    return Estimate(
        f, sig, ev.damping_ratio, ev.damping_sigma, drift, ev.method, ev.reason, ev.path
    )


def static_frames(info: dict[str, Any], t: float) -> list[BaseModel]:
    """Return each model's ``hsv`` frame and model ``bode`` frame (with the modal one)."""
    frames: list[BaseModel] = []
    for m in info.get("models", []):
        mid = m["model"]
        frames.append(HsvMessage(t=t, model=mid, values=m["hsv"]))
        frames.append(
            BodeMessage(
                t=t,
                model=mid,
                freq_hz=m["freq_hz"],
                inputs=m["inputs"],
                outputs=m["outputs"],
                model_response=ComplexMatrix(re=m["H"][0], im=m["H"][1]),
                modal_response=ComplexMatrix(re=m["H_modal"][0], im=m["H_modal"][1]),
            )
        )
    return frames


def _sample(
    mid: str,
    r: dict[str, Any],
    amp: float,
    vel: float,
    e: Estimate | None,
    alarms: AlarmView,
    t: float,
    warmup: Warmup,
) -> ModeSample:
    tracked, why = alarms.tracking_status(mid, r["index"])
    warming = alarms.warming_up(mid, r["index"])
    if r.get("not_tracked"):  # the pipeline never tracks it: say why, for good
        warming, tracked, why = False, False, str(r["not_tracked"])
    elif not warming and e is None and t < warmup.fill_start_s + warmup.warm_s:
        # after a seek: no estimate from this stretch yet, the window is refilling
        warming, tracked = True, False
        why = "no tracked estimate yet: the mode's window is refilling after a seek"
    left = max(0.0, warmup.fill_start_s + warmup.warm_s - t) if warming else None
    return ModeSample(
        index=r["index"],
        reference_frequency_hz=r["frequency_hz"],
        reference_damping_ratio=r["damping_ratio"],
        amplitude=amp,
        velocity_amplitude=vel,
        frequency_hz=e.frequency_hz if e else None,
        frequency_sigma_hz=e.frequency_sigma_hz if e else None,
        damping_ratio=e.damping_ratio if e else None,
        damping_sigma=e.damping_sigma if e else None,
        drift_sigma=e.drift_sigma if e else None,
        frequency_limits_hz=alarms.limits(mid, r["index"], "frequency", r["frequency_hz"]),
        damping_limits=alarms.limits(mid, r["index"], "damping", r["damping_ratio"]),
        tracked=tracked,
        untracked_reason=why,
        tracking_state="warming_up" if warming else "tracked" if tracked else "untracked",
        warmup_left_s=left,
        method=e.method if e and e.method else None,
        outputs_only_reason=e.path if e and e.path else None,
        estimate_reason=e.reason if e and e.reason else None,
    )


def modes_message(
    ev: BlockEvent,
    refs: list[dict[str, Any]],
    estimates: dict[int, Estimate],
    alarms: AlarmView,
    warmup: Warmup,
) -> ModesMessage:
    """Return the ``modes`` frame of one block: amplitudes, latest estimates, their state."""
    samples = [
        _sample(
            ev.model,
            r,
            ev.amplitude[k],
            ev.velocity[k],
            estimates.get(r["index"]),
            alarms,
            ev.t,
            warmup,
        )
        for k, r in enumerate(refs)
    ]
    return ModesMessage(t=ev.t, model=ev.model, modes=samples)


def health_message(ev: BlockEvent) -> HealthMessage:
    """Return the ``health`` frame of one block: NIS against its band, whiteness."""
    p, nis = ev.p, ev.nis
    return HealthMessage(
        t=ev.t,
        model=ev.model,
        nis=nis,
        nis_expected=float(p),
        nis_bounds=list(nis_bounds(p, ev.n)),
        whiteness=ev.whiteness,
        whiteness_bound=whiteness_bound(ev.whiteness_n),
        ok=bool(math.isfinite(nis) and nis < 4 * p),
    )


def bode_message(ev: BodeEvent, static: dict[str, Any]) -> BodeMessage:
    """Return a measured ``bode`` frame (``static``: the model's entry of the info)."""
    return BodeMessage(
        t=ev.t,
        model=ev.model,
        freq_hz=ev.freq_hz,
        inputs=static["inputs"],
        outputs=static["outputs"],
        model_response=ComplexMatrix(re=ev.H_model[0], im=ev.H_model[1]),
        measured_response=ComplexMatrix(re=ev.H[0], im=ev.H[1]),
        coherence=ev.coherence,
    )


def trend_points(bins: list[Bin]) -> list[TrendPoint]:
    """Convert trend bins to message points (empty bins have null values)."""
    return [
        TrendPoint(
            t_s=b.t_s,
            min=b.min if b.n else None,
            mean=b.mean if b.n else None,
            max=b.max if b.n else None,
            n=b.n,
        )
        for b in bins
    ]


def trend_messages(fresh: dict[str, dict[str, list[Bin]]], t: float) -> list[TrendMessage]:
    """Return one ``trend`` frame per resolution with fresh bins (``"1s"``, ``"1m"``)."""
    return [
        TrendMessage(
            t=t,
            resolution=res,  # type: ignore[arg-type,unused-ignore]
            series={k: trend_points(v) for k, v in series.items()},
        )
        for res, series in fresh.items()
        if series
    ]
