"""A session's publisher: sequence numbers, coalescing, one serialisation per frame.

``modes`` and ``health`` frames are coalesced per model to at most one per
``frame_interval_s`` of wall time (the newest kept, sent when the interval is over): at
100x a replay makes ~200 of them a second, more than a screen can draw. Sequence numbers
are given when a frame is sent, so coalescing leaves no gaps; alarm, status, bode, hsv
and trend frames are never held, and a status frame (a pause, the end) first sends what
is held. Inside a batch (the blocks of one worker call, which arrive together) only each
model's newest coalesced frame is sent, when the batch ends.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable

from pydantic import BaseModel

from ..messages import dump
from .fanout import Fanout

__all__ = ["COALESCED", "Publisher"]

#: The frame types that are coalesced (per model).
COALESCED = ("modes", "health")


def _key(msg: BaseModel) -> tuple[str, str]:
    """Return the frame's type and its coalescing key ``type/model``."""
    kind = str(getattr(msg, "type", ""))
    return kind, f"{kind}/{getattr(msg, 'model', '')}"


class Publisher:
    """Sends a session's frames through its fan-out (see the module)."""

    def __init__(
        self,
        fanout: Fanout,
        session_id: str,
        *,
        frame_interval_s: float,
        position_s: Callable[[], float],
    ) -> None:
        self.fanout = fanout
        self.session_id = session_id
        self.frame_interval_s = float(frame_interval_s)
        self._position_s = position_s
        self._held: dict[str, BaseModel] = {}
        self._sent_at: dict[str, float] = {}
        self._flush_handle: asyncio.TimerHandle | None = None
        self._batching = False
        #: called with every frame sent (after its sequence number is given)
        self.on_publish: Callable[[BaseModel], None] | None = None

    def publish(self, msg: BaseModel) -> None:
        """Send a frame to every client (``modes`` and ``health`` coalesced).

        A ``status`` frame first sends the held frames, so a pause or the end of a replay
        leaves every client with the newest rows.
        """
        kind, key = _key(msg)
        if kind == "status":
            self.flush_held()
        elif kind in COALESCED and self.frame_interval_s > 0:
            now = time.monotonic()
            if self._batching or now - self._sent_at.get(key, -math.inf) < self.frame_interval_s:
                self._held[key] = msg  # a newer one replaces it
                if not self._batching:
                    self._arm_flush()
                return
            self._held.pop(key, None)
            self._sent_at[key] = now
        self._emit(msg)

    def begin_batch(self) -> None:
        """Hold every coalesced frame until :meth:`end_batch` (only the newest is sent)."""
        self._batching = self.frame_interval_s > 0

    def end_batch(self) -> None:
        """End a batch: send the held frames whose interval is over (idempotent)."""
        if self._batching:
            self._batching = False
            if self._held:
                self._flush_due()

    def _emit(self, msg: BaseModel) -> None:
        """Give a frame its sequence number, serialise it once, offer it to every client."""
        seq = self.fanout.next_seq()
        msg = msg.model_copy(update={"seq": seq, "session": self.session_id})
        kind, key = _key(msg)
        if kind in COALESCED:  # what a client that lost frames gets again (Fanout.take)
            self.fanout.latest[key] = msg
        self.fanout.t = self._position_s()
        self.fanout.publish_text(dump(msg))
        if self.on_publish is not None:
            self.on_publish(msg)

    def flush_held(self) -> None:
        """Send every held (coalesced) frame now."""
        self.cancel()
        held, self._held = self._held, {}
        now = time.monotonic()
        for key, msg in held.items():
            self._sent_at[key] = now
            self._emit(msg)

    def _flush_due(self) -> None:
        """Send the held frames whose interval is over; the others when it is."""
        now = time.monotonic()
        for key in [
            k for k in self._held if now - self._sent_at.get(k, -math.inf) >= self.frame_interval_s
        ]:
            self._sent_at[key] = now
            self._emit(self._held.pop(key))
        if self._held:
            self._arm_flush()

    def _arm_flush(self) -> None:
        if self._flush_handle is not None:
            return
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:  # no loop (a synchronous caller): send at once
            self.flush_held()
            return
        self._flush_handle = loop.call_later(self.frame_interval_s, self.flush_held)

    def cancel(self) -> None:
        """Forget the pending flush timer (the held frames stay held)."""
        if self._flush_handle is not None:
            self._flush_handle.cancel()
            self._flush_handle = None
