"""The tracking gate: which modes the tracker locks on, and why the others are not tracked.

Only modes the tracker locks on alarm. It is judged from the reference period, against the
mode *as operated*: a damping loop closed on the mode (the IP's velocity-damping loops bring
Q from 20-50 to 7-9) makes its damping 1.6 to 4 times the open-loop model's, and that is the
damping the tracker should find and the frequency's physics limit is computed with
(:func:`observer.frequency_uncertainty` of each window's own fit). So a mode is trackable
when, over the reference period,

- its tracked damping's median is at least ``1 / max_damping_ratio_error`` of the model's
  (a loop adds damping; a fit far below the model's is a periodogram spike, not the mode)
  and below ``max_reference_damping`` (an overdamped pair as operated has no frequency);
- the robust spread of its single-window frequencies, in units of each window's physics
  limit at its own fitted damping, is at most ``max_excess`` (``bench/detection.py``: the
  well-excited modes' scatter is 0.2 to 1.0 times the limit, the weak or spurious ones'
  1.9 to 14 times: a tracker fitting noise or a neighbour fails here, whatever damping it
  reports).

The rest (weakly excited or spurious modes of an identified model) are tracked and
published but never alarm; :func:`tracking_status` says why.
"""

from __future__ import annotations

import math

from .detectors import ModeDetector
from .thresholds import Thresholds

__all__ = ["overdamped", "trackable", "tracking_status"]


def overdamped(th: Thresholds, d: ModeDetector | None) -> bool:
    """Whether the model's own damping ratio for this mode is past a resonance's.

    Identified models carry a few pole pairs at damping ratios of 0.4 to 1 (noise
    dynamics, not modes of the suspension); the tracker can still match a pole to them,
    and their frequency alarms were spurious.
    """
    return d is not None and d.reference >= th.max_reference_damping


def _operated_damping(d: ModeDetector) -> float:
    """Return the reference period's median tracked damping ratio (NaN before it ends)."""
    if d.calibration is None:
        return math.nan
    return d.reference * (1.0 + d.calibration.baseline)


def _damping_fault(th: Thresholds, d: ModeDetector | None) -> str | None:
    """Why the reference period's tracked damping says the tracker is not locked, if so."""
    if d is None or d.calibration is None:
        return "no damping estimate over the reference period"
    zeta = _operated_damping(d)
    r = th.max_damping_ratio_error
    if not zeta * r >= d.reference:
        return (
            f"tracked damping ratio {zeta:.2g} over the reference period, under 1/{r:g} of "
            f"the model's {d.reference:.2g}: a narrow spike, the tracker does not lock on it"
        )
    if zeta >= th.max_reference_damping:
        return (
            f"tracked damping ratio {zeta:.2g} over the reference period: overdamped as "
            "operated, no frequency to track"
        )
    return None


def trackable(th: Thresholds, f: ModeDetector | None, d: ModeDetector | None) -> bool:
    """Whether the tracker locks on the mode of frequency detector ``f``, damping ``d``."""
    if f is None or f.calibration is None or overdamped(th, d):
        return False
    if len(f.raw) < th.min_gate_points:
        # too short a reference to judge the tracker: the benefit of the doubt, unless it
        # had many windows and matched a pole in few (then it is not locked on)
        return f.ref_seen < 2 * th.min_gate_points
    if _damping_fault(th, d) is not None:
        return False
    return bool(f.excess <= th.max_excess)


def tracking_status(
    th: Thresholds, f: ModeDetector | None, d: ModeDetector | None
) -> tuple[bool, str | None]:
    """Return whether a mode is tracked and, when not, why (for the dashboard)."""
    if f is None or f.n_seen == 0:
        return False, "no tracked estimate yet: the mode's window is still filling"
    if f.n_valid == 0:
        return False, "the tracker matched no pole to this mode in any window so far"
    if overdamped(th, d):
        zeta = d.reference if d is not None else math.nan
        return False, (
            f"the model's damping ratio is {zeta:.2g}: an overdamped pole pair, "
            "not a resonance, so it has no frequency to drift"
        )
    if f.calibration is None and 2 * f.n_valid < f.n_seen:
        # before the reference period ends: a mode the data do not hold still gives a
        # periodogram spike now and then (1 window in 10 or so), a real one nearly always
        return False, (
            f"the tracker matched a pole to this mode in only {f.n_valid} of "
            f"{f.n_seen} windows so far (weakly excited or not in the data)"
        )
    if f.calibration is None or trackable(th, f, d):
        return True, None
    if len(f.raw) < th.min_gate_points:
        return False, (
            f"the tracker matched a pole to this mode in only {len(f.raw)} of "
            f"{f.ref_seen} windows of the reference period"
        )
    fault = _damping_fault(th, d)
    if fault is not None:
        return False, fault
    return False, (
        f"tracked frequency scatter {f.excess:.2g} times the physics limit over the "
        "reference period (weakly excited or spurious mode)"
    )
