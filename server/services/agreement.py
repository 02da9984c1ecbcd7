"""Whether the LVDT and the accelerometer observers of a session see the same modes.

A session running an LVDT model and an accelerometer model of the same suspension (the
paper's two models, Eqs. 7-12) watches the same motion through two kinds of sensor. Per
mode matched between the two models (:func:`observer.match_modes` on frequency and shape
at their shared readouts, then within :data:`MATCH_TOLERANCE` in frequency;
:mod:`.agreement_modes`), :class:`AgreementMonitor` compares

* the tracked frequencies and damping ratios, ``|a - b| / sqrt(sigma_a^2 + sigma_b^2)``
  with the trackers' own sigmas;
* the amplitudes in a common unit, displacement: the RMS of the mode's contribution to
  its main readout (``C_modal`` columns times the block's modal-state RMS, quadrature
  states adding in power), the accelerometer's divided by ``w^2`` (a narrow-band mode's
  acceleration is ``-w^2`` times its displacement; the ring's tilt term ``g theta`` is
  left out: on the simulator's plant it is 2-3 % at the IP modes). Over
  :data:`AMPLITUDE_WINDOW_S` their ratio's log has the sigma
  ``sqrt(CALIBRATION_TOLERANCE^2 + scatter^2)``: the two sensors' calibrations are known to
  a few per cent, and the scatter of the per-block ratio over the window's independent
  stretches (the mode's envelope correlation time ``1 / (2 pi zeta f)``).

A quantity beyond :data:`K_SIGMA` sigmas for :data:`HOLD_S` raises a ``sensor_disagreement``
alarm naming the mode and both models, never a mode alarm: the suspension is the same for
both observers, so one of the sensors (or its model) is wrong. Its severity is MINOR when
only the amplitudes disagree (a calibration: frequency and damping do not depend on a
sensor's gain, so the mode alarms stay meaningful) and INVALID when a frequency or a
damping ratio does (one of the observers tracks something else: its mode estimates are
not to be trusted).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from ..messages import AgreementMessage, AlarmInfo
from ..messages_agreement import ModeAgreement
from .agreement_modes import (
    MATCH_TOLERANCE,
    Kind,
    ModeGeometry,
    ModelSensors,
    pair_modes,
    sensor_kind,
)
from .alarms.lifecycle import Reading
from .events import BlockEvent, Event, TrackEvent

__all__ = [
    "AMPLITUDE_WINDOW_S",
    "CALIBRATION_TOLERANCE",
    "FRAME_EVERY_S",
    "HOLD_S",
    "K_SIGMA",
    "MATCH_TOLERANCE",
    "AgreementMonitor",
    "ModeGeometry",
    "ModelSensors",
    "pair_modes",
    "sensor_kind",
]

#: A quantity further apart than this many sigmas disagrees.
K_SIGMA = 3.0
#: How long a disagreement must last before the alarm fires (and an agreement to clear it).
HOLD_S = 300.0
#: The window (time constant) of the amplitude comparison, s.
AMPLITUDE_WINDOW_S = 600.0
#: Relative calibration tolerance of the two sensors' amplitudes (1 sigma, log).
CALIBRATION_TOLERANCE = 0.04
#: Session seconds between two agreement frames (and alarm readings).
FRAME_EVERY_S = 1.0

Apply = Callable[[float, str, int, Reading], list[AlarmInfo]]


@dataclass
class _Decaying:
    """Exponentially weighted mean and mean square over a time constant."""

    tau_s: float
    w: float = 0.0
    s: float = 0.0
    s2: float = 0.0
    t: float | None = None
    span_s: float = 0.0

    def add(self, t: float, x: float, dt: float) -> None:
        if self.t is not None:
            decay = math.exp(-max(0.0, t - self.t) / self.tau_s)
            self.w, self.s, self.s2 = self.w * decay, self.s * decay, self.s2 * decay
            self.span_s += max(0.0, t - self.t)
        self.t = t
        self.w += dt
        self.s += x * dt
        self.s2 += x * x * dt

    @property
    def mean(self) -> float:
        return self.s / self.w if self.w > 0 else math.nan

    @property
    def std(self) -> float:
        if self.w <= 0:
            return math.nan
        return math.sqrt(max(0.0, self.s2 / self.w - self.mean**2))


@dataclass
class _Pair:
    """One matched mode: the latest estimates of each side and the amplitude statistics."""

    lvdt: ModeGeometry
    acc: ModeGeometry
    dof: str
    track: dict[Kind, TrackEvent] = field(default_factory=dict)
    power: dict[Kind, tuple[float, float]] = field(default_factory=dict)  # kind -> (t, amp^2)
    ms: dict[Kind, _Decaying] = field(default_factory=dict)
    log_ratio: _Decaying = field(default_factory=lambda: _Decaying(AMPLITUDE_WINDOW_S))

    def __post_init__(self) -> None:
        self.ms = {"lvdt": _Decaying(AMPLITUDE_WINDOW_S), "acc": _Decaying(AMPLITUDE_WINDOW_S)}


def _sigmas(a: float, sa: float, b: float, sb: float) -> float | None:
    s = math.hypot(sa, sb)
    if not all(math.isfinite(v) for v in (a, b, s)) or s <= 0:
        return None
    return abs(a - b) / s


class AgreementMonitor:
    """Per matched mode, the agreement of a session's LVDT and accelerometer observers.

    Feed it the pipeline's events (:meth:`observe`); :meth:`frames` gives the
    ``agreement`` frames and :meth:`readings` the alarm readings, keyed by the pair's
    alarm model (``"<lvdt id>+<acc id>"``) and the LVDT mode index.
    """

    def __init__(self, models: Sequence[ModelSensors]) -> None:
        lvdt = [m for m in models if m.kind == "lvdt"]
        acc = [m for m in models if m.kind == "acc"]
        self.pairs: dict[tuple[str, str], list[_Pair]] = {}
        for lm in lvdt:
            for am in acc:
                self.pairs[(lm.model_id, am.model_id)] = [
                    _Pair(a, b, max(a.c0, key=lambda d: math.hypot(a.c0[d], a.c1[d])))
                    for a, b in pair_modes(lm, am)
                ]
        self._last_t = -math.inf
        self._last_frame_t = -math.inf
        #: the newest frames, for a client that connects
        self.latest: list[AgreementMessage] = []

    @classmethod
    def for_session(
        cls,
        models: Iterable[tuple[str, Mapping[str, Any]]],
        refs: Mapping[str, Sequence[Mapping[str, Any]]],
    ) -> AgreementMonitor:
        """Build it from the session's ``(id, document)`` models and static mode tables."""
        sensors = [
            s
            for mid, doc in models
            if (s := ModelSensors.from_document(mid, doc, refs.get(mid, []))) is not None
        ]
        return cls(sensors)

    @property
    def active(self) -> bool:
        """Whether the session has an LVDT and an accelerometer model to compare."""
        return bool(self.pairs)

    def reset(self) -> None:
        """Forget every estimate (a seek or a new pass: session time starts again)."""
        for pairs in self.pairs.values():
            for p in pairs:
                p.track.clear()
                p.power.clear()
                p.__post_init__()
                p.log_ratio = _Decaying(AMPLITUDE_WINDOW_S)

    def observe(self, events: Sequence[Event]) -> None:
        """Take one batch of pipeline events."""
        for ev in events:
            if isinstance(ev, BlockEvent | TrackEvent):
                if ev.t < self._last_t - 1e-9:
                    self.reset()
                    self._last_frame_t = -math.inf
                self._last_t = ev.t
            if isinstance(ev, TrackEvent):
                self._on_track(ev)
            elif isinstance(ev, BlockEvent):
                self._on_block(ev)

    def _sides(self, model: str) -> Iterable[tuple[Kind, _Pair]]:
        for (lid, aid), pairs in self.pairs.items():
            if model in (lid, aid):
                kind: Kind = "lvdt" if model == lid else "acc"
                for p in pairs:
                    yield kind, p

    def _on_track(self, ev: TrackEvent) -> None:
        for kind, p in self._sides(ev.model):
            mode = p.lvdt if kind == "lvdt" else p.acc
            if mode.index == ev.mode and math.isfinite(ev.frequency_hz):
                p.track[kind] = ev

    def _on_block(self, ev: BlockEvent) -> None:
        for kind, p in self._sides(ev.model):
            mode = p.lvdt if kind == "lvdt" else p.acc
            if mode.position >= len(ev.amplitude):
                continue
            a, v = ev.amplitude[mode.position], ev.velocity[mode.position]
            c0, c1 = mode.c0.get(p.dof, 0.0), mode.c1.get(p.dof, 0.0)
            power = (c0 * a) ** 2 + (c1 * v) ** 2
            if kind == "acc":
                power /= (2 * math.pi * mode.frequency_hz) ** 4
            if not math.isfinite(power):
                continue
            dt = float(ev.n)  # weights in samples: every block counts for its length
            p.ms[kind].add(ev.t, power, dt)
            p.power[kind] = (ev.t, power)
            other = p.power.get("acc" if kind == "lvdt" else "lvdt")
            if other is not None and abs(other[0] - ev.t) < 1e-9 and power > 0 and other[1] > 0:
                ratio = power / other[1] if kind == "acc" else other[1] / power
                p.log_ratio.add(ev.t, 0.5 * math.log(ratio), dt)

    # ------------------------------------------------------------------ verdicts
    def _amplitude(self, p: _Pair) -> tuple[float | None, float | None, float | None, float | None]:
        """Return (lvdt amplitude, acc amplitude, ratio, sigmas), None while warming up."""
        ml, ma, lr = p.ms["lvdt"], p.ms["acc"], p.log_ratio
        if min(ml.span_s, ma.span_s, lr.span_s) < AMPLITUDE_WINDOW_S / 2:
            return None, None, None, None
        amp_l, amp_a = math.sqrt(ml.mean), math.sqrt(ma.mean)
        if not (amp_l > 0 and amp_a > 0):
            return amp_l, amp_a, None, None
        ratio = amp_a / amp_l
        t_c = 1.0 / (2 * math.pi * max(p.lvdt.damping_ratio, 1e-3) * p.lvdt.frequency_hz)
        n_eff = max(1.0, min(lr.span_s, AMPLITUDE_WINDOW_S) / t_c)
        sigma = math.hypot(CALIBRATION_TOLERANCE, lr.std / math.sqrt(n_eff))
        return amp_l, amp_a, ratio, abs(math.log(ratio)) / sigma

    def _entry(self, p: _Pair) -> ModeAgreement:
        tl, ta = p.track.get("lvdt"), p.track.get("acc")
        fz = dz = None
        if tl is not None and ta is not None:
            fz = _sigmas(
                tl.frequency_hz, tl.frequency_sigma_hz, ta.frequency_hz, ta.frequency_sigma_hz
            )
            dz = _sigmas(tl.damping_ratio, tl.damping_sigma, ta.damping_ratio, ta.damping_sigma)
        amp_l, amp_a, ratio, az = self._amplitude(p)
        scores = {"frequency": fz, "damping": dz, "amplitude": az}
        known = {k: v for k, v in scores.items() if v is not None}
        worst = max(known, key=lambda k: known[k]) if known else None
        if worst is not None and known[worst] > K_SIGMA:
            state: Literal["agree", "disagree", "warming_up"] = "disagree"
            message = (
                f"the {worst} differs by {known[worst]:.1f} sigma between the LVDT and the "
                "accelerometer observers: a sensor or its model is wrong, not the suspension"
            )
        elif fz is None or az is None:
            state, message = "warming_up", "waiting for both trackers and the amplitude window"
        else:
            state, message = "agree", f"within {K_SIGMA:g} sigma in frequency, damping, amplitude"
        return ModeAgreement(
            lvdt_mode=p.lvdt.index,
            acc_mode=p.acc.index,
            reference_frequency_hz=p.lvdt.frequency_hz,
            state=state,
            lvdt_frequency_hz=None if tl is None else tl.frequency_hz,
            acc_frequency_hz=None if ta is None else ta.frequency_hz,
            frequency_sigmas=fz,
            lvdt_damping_ratio=None if tl is None else tl.damping_ratio,
            acc_damping_ratio=None if ta is None else ta.damping_ratio,
            damping_sigmas=dz,
            lvdt_amplitude_m=amp_l,
            acc_amplitude_m=amp_a,
            amplitude_ratio=ratio,
            amplitude_sigmas=az,
            worst=worst,
            message=message,
        )

    def frames(self, t: float) -> list[AgreementMessage]:
        """Return one ``agreement`` frame per (LVDT model, accelerometer model) pair."""
        return [
            AgreementMessage(
                t=t,
                lvdt_model=lid,
                acc_model=aid,
                model=f"{lid}+{aid}",
                k_sigma=K_SIGMA,
                modes=[self._entry(p) for p in pairs],
            )
            for (lid, aid), pairs in self.pairs.items()
        ]

    def readings(self, frames: Sequence[AgreementMessage]) -> list[tuple[str, int, Reading]]:
        """Return the alarm readings ``(alarm model, LVDT mode, reading)`` of the frames."""
        return [(fr.model, e.lvdt_mode, _reading(fr, e)) for fr in frames for e in fr.modes]

    def step(
        self, events: Sequence[Event], t: float, apply: Apply
    ) -> tuple[list[AgreementMessage], list[AlarmInfo]]:
        """Take a batch of events; return the frames to publish and the changed alarms.

        Frames (and alarm readings) come at most every :data:`FRAME_EVERY_S` of session
        time; ``apply(t, alarm model, mode, reading)`` feeds the alarm engine.
        """
        if not self.active:
            return [], []
        self.observe(events)
        if t - self._last_frame_t < FRAME_EVERY_S and t >= self._last_frame_t:
            return [], []
        self._last_frame_t = t
        frames = self.frames(t)
        changed: list[AlarmInfo] = []
        for model, mode, r in self.readings(frames):
            changed += apply(t, model, mode, r)
        self.latest = frames
        return frames, changed


def _reading(fr: AgreementMessage, e: ModeAgreement) -> Reading:
    scores = [
        (k, v)
        for k, v in (
            ("frequency", e.frequency_sigmas),
            ("damping", e.damping_sigmas),
            ("amplitude", e.amplitude_sigmas),
        )
        if v is not None
    ]
    score = max((v for _, v in scores), default=0.0)
    bad = [k for k, v in scores if v > K_SIGMA]
    severity: Literal["MINOR", "INVALID"] = "MINOR" if bad in ([], ["amplitude"]) else "INVALID"
    detail = ", ".join(f"{k} {v:.1f} sigma" for k, v in scores)
    ratio = "" if e.amplitude_ratio is None else f", amplitude ratio {e.amplitude_ratio:.3g}"
    return Reading(
        score=score,
        set_at=K_SIGMA,
        clear_at=0.8 * K_SIGMA,
        severity=severity,
        value=score,
        reference=K_SIGMA,
        message=(
            f"sensor disagreement on mode {e.lvdt_mode} ({e.reference_frequency_hz:.4g} Hz) "
            f"between LVDT model {fr.lvdt_model} and accelerometer model {fr.acc_model} "
            f"(its mode {e.acc_mode}): {detail}{ratio}; a sensor's calibration or its model "
            "is wrong, not the suspension"
        ),
        hold_s=HOLD_S,
    )
