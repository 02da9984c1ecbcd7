"""A session's start-up progress, as the status frame and ``GET /api/sessions/{id}`` say it.

A session starts in four phases (:data:`server.messages.STARTUP_PHASES`): its worker
starts (a spawned process imports numpy, scipy and the observer: a second or more on a
loaded machine, nothing when the pool's worker is up already), the worker builds the
observers (Kalman gains, modal form, Bode matrices of each model), the tracking windows
fill with data until the first tracked estimate (the warm-up, in session time), and it
runs. Before, the dashboard guessed from its own clock; now it shows these words.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..messages import STARTUP_PHASES, StartupPhase, StartupProgress
from .session_events import EventDispatch

__all__ = ["Startup", "StartupFacts", "startup_progress"]

#: Share of the whole start the worker and the observers take (the warm-up the rest).
_WORKER_SHARE, _OBSERVERS_SHARE = 0.1, 0.2


@dataclass(frozen=True)
class StartupFacts:
    """What the progress is computed from (the session hands these in)."""

    phase: StartupPhase
    n_models: int
    shared_with: int
    filled_s: float
    warm_s: float


def startup_progress(f: StartupFacts) -> StartupProgress:
    """Return the progress of a session's start in ``phase`` (a pure function of ``f``)."""
    if f.phase == "worker":
        where = (
            f"a worker shared with {f.shared_with} other session{'s' * (f.shared_with != 1)}"
            if f.shared_with
            else "its worker process"
        )
        return StartupProgress(phase="worker", fraction=0.0, detail=f"starting {where}")
    if f.phase == "observers":
        models = f"{f.n_models} model{'s' * (f.n_models != 1)}"
        return StartupProgress(
            phase="observers",
            fraction=_WORKER_SHARE,
            detail=f"building the observers of {models}: Kalman gains, modal form, Bode",
        )
    if f.phase == "warmup":
        done = min(1.0, max(0.0, f.filled_s / f.warm_s)) if f.warm_s > 0 else 1.0
        return StartupProgress(
            phase="warmup",
            fraction=round(_OBSERVERS_SHARE + (1 - _OBSERVERS_SHARE) * done, 4),
            detail=(
                f"warming up: {min(f.filled_s, f.warm_s):.0f} of the {f.warm_s:.0f} s of data "
                "the tracking windows need for the first estimates"
            ),
        )
    return StartupProgress(phase="running", fraction=1.0, detail="running")


class Startup:
    """One session's start-up phase: it moves forward only."""

    def __init__(
        self, dispatch: EventDispatch, *, n_models: int, shared_with: Callable[[], int]
    ) -> None:
        self.dispatch = dispatch
        self.n_models = n_models
        self._shared_with = shared_with
        self.phase: StartupPhase = "worker"

    def to(self, phase: StartupPhase) -> bool:
        """Move to ``phase`` if it is further on; return whether the phase changed."""
        if STARTUP_PHASES.index(phase) <= STARTUP_PHASES.index(self.phase):
            return False
        self.phase = phase
        return True

    def check_warm(self, position_s: float) -> bool:
        """End the warm-up at the first tracked estimate, a full window, or with no mode.

        Returns whether the phase changed (the session then sends a status frame).
        """
        d = self.dispatch
        filled = position_s - d.fill_start_s
        if self.phase == "warmup" and (d.estimated or d.tracked_modes == 0 or filled >= d.warm_s):
            return self.to("running")
        return False

    def progress(self, position_s: float) -> StartupProgress:
        """Return the progress now (``position_s``: the session's position)."""
        d = self.dispatch
        return startup_progress(
            StartupFacts(
                phase=self.phase,
                n_models=self.n_models,
                shared_with=self._shared_with(),
                filled_s=position_s - d.fill_start_s,
                warm_s=d.warm_s,
            )
        )
