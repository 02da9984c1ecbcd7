"""The per-session numerics: observers, tracking, health, Bode, over a stream of blocks.

A :class:`Pipeline` is plain synchronous code with no asyncio and no I/O besides reading
its recording, so it runs unchanged in a worker process (:mod:`server.services.worker`)
or, in tests, in a thread. ``advance(target_s)`` processes a replay's whole blocks up to
``target_s``, ``feed(data)`` a live session's blocks; both return frozen, picklable
events (:mod:`server.services.events`) for the session to publish. Each model's part is a
:class:`~server.services.model_runtime.ModelRuntime`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from observer import (
    MAX_RESONANCE_DAMPING,
    FloatArray,
    KalmanObserver,
    bode_matrix,
    modal_form,
    model_from_document,
    track_modes,
    transfer_function_estimate,
    whiteness,
)

from .buffers import Ring, Stage
from .errors import InvalidInputError
from .events import BlockEvent, BodeEvent, Event, NoDataEvent, TrackEvent
from .model_runtime import ModelRuntime, lists, shadowed_modes, static_entry
from .sensor_check import SensorCheck
from .sources import SignalSource, open_source

__all__ = ["ModelRuntime", "Pipeline", "PipelineConfig", "shadowed_modes"]


@dataclass(frozen=True)
class PipelineConfig:
    """What a worker needs to rebuild a session's numerics from scratch."""

    session_id: str
    source_path: str | None
    models: tuple[tuple[str, dict[str, Any]], ...]
    sample_rate_hz: float = 0.0
    block_s: float = 0.2
    fast_block_s: float = 10.0
    tracking_window_s: float = 1800.0
    tracking_min_window_s: float = 120.0
    tracking_periods: float = 100.0
    tracking_step_s: float = 30.0
    bode_every_s: float = 120.0
    health_window_s: float = 60.0
    extra: dict[str, Any] = field(default_factory=dict)


class Pipeline:
    """Observers, tracking and health for one session (replay or live)."""

    def __init__(self, cfg: PipelineConfig) -> None:
        self.cfg = cfg
        self.source: SignalSource | None = (
            open_source(Path(cfg.source_path)) if cfg.source_path else None
        )
        fs = self.source.sample_rate_hz if self.source else cfg.sample_rate_hz
        if not fs > 0:
            raise InvalidInputError("a session needs a positive sample rate")
        self.fs = float(fs)
        self.models: list[ModelRuntime] = []
        names: list[str] = []
        parsed = [(mid, model_from_document(doc)) for mid, doc in cfg.models]
        for _, m in parsed:
            for s in (*m.input_names, *m.output_names):
                if s not in names:
                    names.append(s)
        if self.source is not None:
            missing = [s for s in names if s not in self.source.signals]
            if missing:
                raise InvalidInputError(
                    f"the recording lacks the signals {', '.join(missing)} that the models need"
                )
        self.signals = names
        for mid, m in parsed:
            if abs(m.sample_rate_hz - self.fs) > 1e-6 * self.fs:
                raise InvalidInputError(
                    f"model {mid} runs at {m.sample_rate_hz:g} Hz, the data at {self.fs:g} Hz"
                )
            modal = modal_form(m)
            Tinv = np.asarray(np.linalg.inv(modal.T), dtype=np.float64)
            # resonances only: over-damped pairs and poles near Nyquist are not modes
            # one can track (identification leaves a few such in a 30-state model)
            res = tuple(
                r
                for r in modal.modes
                if len(r.states) == 2
                and r.damping_ratio < MAX_RESONANCE_DAMPING
                and r.frequency_hz < 0.2 * self.fs
            )
            self.models.append(
                ModelRuntime(
                    model_id=mid,
                    model=m,
                    stream=KalmanObserver(m),
                    Tinv=Tinv,
                    refs=res,
                    in_idx=[names.index(s) for s in m.input_names],
                    out_idx=[names.index(s) for s in m.output_names],
                    innovations=Ring(m.n_outputs, int(cfg.health_window_s * self.fs)),
                    not_tracked=shadowed_modes(modal, res),
                )
            )
        # every readout a model takes is checked for a dead, saturated or stepping sensor
        self._sensor_rows = sorted({i for rt in self.models for i in rt.out_idx})
        self.sensors = SensorCheck([names[i] for i in self._sensor_rows])
        keep = cfg.tracking_window_s + 10.0
        q1 = max(1, round(self.fs / 10.0))
        self.stage1 = Stage(len(names), self.fs, q1, keep)
        self.stage2 = Stage(len(names), self.stage1.fs, 10, keep)
        self.position_s = 0.0
        self._last_bode_s = -math.inf

    # ------------------------------------------------------------------ properties
    @property
    def duration_s(self) -> float | None:
        """Length of the recording, None for a live session."""
        return None if self.source is None else float(self.source.duration_s)

    def info(self) -> dict[str, Any]:
        """Return static facts about the session, and the per-model static frames."""
        return {
            "sample_rate_hz": self.fs,
            "duration_s": self.duration_s,
            # a live session has no source; a recording without a name takes the session's
            "suspension": (self.source.suspension if self.source else "")
            or str(self.cfg.extra.get("suspension", "")),
            "signals": self.signals,
            "models": [static_entry(rt, self.fs) for rt in self.models],
        }

    # ------------------------------------------------------------------ driving
    def seek(self, position_s: float) -> None:
        """Jump to ``position_s``: observers restart from zero, buffers are emptied."""
        dur = self.duration_s
        self.position_s = max(0.0, min(float(position_s), dur if dur is not None else math.inf))
        for rt in self.models:
            rt.stream.reset()
            rt.innovations.clear()
            rt.last_track_s.clear()
        self.stage1.reset()
        self.stage2.reset()
        self.sensors.reset()
        self._last_bode_s = -math.inf

    def feed(self, data: FloatArray) -> list[Event]:
        """Process live samples ``(n_signals, n_samples)`` (the :attr:`signals` rows).

        The session gathers the frames into whole blocks (:mod:`.live`) before they
        cross to the worker; a last partial block is processed as it is.
        """
        if data.ndim != 2 or data.shape[0] != len(self.signals):
            raise InvalidInputError(
                f"live samples have shape {data.shape}, expected ({len(self.signals)}, n)"
            )
        nb = max(1, round(self.cfg.block_s * self.fs))
        events: list[Event] = []
        for k in range(0, data.shape[1], nb):
            events.extend(self._block(data[:, k : k + nb]))
        return events

    def advance(self, target_s: float, *, fast: bool = False) -> list[Event]:
        """Process the recording's whole blocks up to ``target_s`` (a replay)."""
        if self.source is None:
            raise InvalidInputError("a live session is fed, not advanced")
        events: list[Event] = []
        block_s = self.cfg.fast_block_s if fast else self.cfg.block_s
        nb = max(1, round(block_s * self.fs))
        dur = float(self.source.duration_s)
        target = min(float(target_s), dur)
        while self.position_s + nb / self.fs <= target + 1e-9 or (
            target >= dur - 1e-9 and self.position_s < dur - 0.5 / self.fs
        ):
            stop = min(self.position_s + nb / self.fs, dur)
            _, data = self.source.read(self.signals, self.position_s, stop)
            if data.shape[1] == 0:
                self.position_s = round(stop * self.fs) / self.fs
                events.append(NoDataEvent(t=stop))
                continue
            events.extend(self._block(data))
            self.position_s = round(stop * self.fs) / self.fs  # no drift from adding
        return events

    # ------------------------------------------------------------------ numerics
    def _block(self, data: FloatArray) -> list[Event]:
        n = data.shape[1]
        t_end = self.position_s + n / self.fs
        if self.source is None:  # a replay's position moves in advance, by whole samples
            self.position_s = t_end
        bad = ~np.isfinite(data)
        events: list[Event] = []
        if bad.mean() > 0.5:
            return [NoDataEvent(t=t_end)]
        checked = self.sensors.check(t_end, data[self._sensor_rows])
        faults = tuple((f.channel, f.reason) for f in checked)
        if bad.any():
            data = np.where(bad, 0.0, data)
        self.stage2.push(self.stage1.push(data))
        for rt in self.models:
            u = data[rt.in_idx]
            y = data[rt.out_idx]
            out = rt.stream.update(u, y)
            rt.innovations.push(out.innovations)
            Z = rt.Tinv @ out.states
            # the block's estimates before its block event: the modes frame built on it
            # shows them (the other way round, the row stayed one estimate behind the
            # trends, for good at the end of a replay)
            events.extend(self._track(rt, t_end))
            events.append(
                BlockEvent(
                    t=t_end,
                    model=rt.model_id,
                    amplitude=tuple(float(np.sqrt(np.mean(Z[r.states[0]] ** 2))) for r in rt.refs),
                    velocity=tuple(float(np.sqrt(np.mean(Z[r.states[1]] ** 2))) for r in rt.refs),
                    nis=float(np.mean(out.nis)),
                    n=int(n),
                    p=rt.model.n_outputs,
                    whiteness=whiteness(rt.innovations.last(rt.innovations.count)),
                    whiteness_n=rt.innovations.count,
                    sensor_faults=faults,
                )
            )
        if t_end - self._last_bode_s >= self.cfg.bode_every_s:
            self._last_bode_s = t_end
            events.extend(self._measured_bode(t_end))
        return events

    def _mode_window(self, f_hz: float) -> float:
        c = self.cfg
        return float(
            min(c.tracking_window_s, max(c.tracking_min_window_s, c.tracking_periods / f_hz))
        )

    def _track(self, rt: ModelRuntime, t: float) -> list[Event]:
        due: list[int] = []
        for k, r in enumerate(rt.refs):
            if k in rt.not_tracked:
                continue
            win = self._mode_window(r.frequency_hz)
            step = max(self.cfg.tracking_step_s, win / 10)
            if t - rt.last_track_s.get(k, -math.inf) >= step:
                due.append(k)
        if not due:
            return []
        # the modes that compete for the window's poles: every tracked one
        comp = [k for k in range(len(rt.refs)) if k not in rt.not_tracked]
        pos = {k: i for i, k in enumerate(comp)}
        f_ref = np.array([rt.refs[k].frequency_hz for k in comp])
        z_ref = np.array([rt.refs[k].damping_ratio for k in comp])
        shapes = np.array([rt.refs[k].shape for k in comp], dtype=np.complex128)
        out: list[Event] = []
        for k in due:
            r = rt.refs[k]
            stage = self.stage2 if r.frequency_hz * 8 < self.stage2.fs else self.stage1
            win = self._mode_window(r.frequency_hz)
            need = int(win * stage.fs)
            have = stage.ring.count
            if have < min(need, int(self.cfg.tracking_min_window_s * stage.fs)):
                continue
            rt.last_track_s[k] = t
            W = stage.ring.last(need)
            Y = W[[self.signals.index(s) for s in rt.model.output_names]]
            # the drives are known: the tracker fits the mode's response to them (ARX)
            U = W[[self.signals.index(s) for s in rt.model.input_names]] if rt.in_idx else None
            est = track_modes(Y, stage.fs, f_ref, z_ref, shapes=shapes, only=[pos[k]], u=U)[0]
            out.append(
                TrackEvent(
                    t=t,
                    model=rt.model_id,
                    mode=r.index,
                    frequency_hz=float(est.frequency_hz),
                    frequency_sigma_hz=float(est.frequency_sigma_hz),
                    fit_frequency_sigma_hz=float(est.fit_frequency_sigma_hz),
                    damping_ratio=float(est.damping_ratio),
                    damping_sigma=float(est.damping_sigma),
                    window_s=float(est.duration_s),
                    method=str(est.method),
                    reason=est.reason,
                    path=est.path,
                )
            )
        return out

    def _measured_bode(self, t: float) -> list[Event]:
        out: list[Event] = []
        st = self.stage1
        if st.ring.count < 60 * st.fs:
            return out
        data = st.ring.last(st.ring.count)
        for rt in self.models:
            u = data[rt.in_idx]
            y = data[rt.out_idx]
            if not np.any(np.std(u, axis=1) > 0):
                continue
            nper = int(min(u.shape[1], max(256, 2 ** int(math.log2(max(2, u.shape[1] // 8))))))
            est = transfer_function_estimate(u, y, st.fs, nperseg=nper)
            # the wire keeps one coherence per input-output cell: each output's multiple
            # coherence with all inputs (the ordinary coherence for one input)
            coh = np.broadcast_to(est.coherence[:, None, :], est.H.shape)
            out.append(
                BodeEvent(
                    t=t,
                    model=rt.model_id,
                    freq_hz=est.freq_hz.tolist(),
                    H=lists(est.H),
                    H_model=lists(bode_matrix(rt.model, est.freq_hz)),
                    coherence=np.round(coh, 4).tolist(),
                )
            )
        return out
