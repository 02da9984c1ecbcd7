"""Per-client fan-out: each websocket client has its own bounded queue and sender.

A frame is serialised once and offered to every client. A client whose queue is full
loses its oldest frames (never the newest, never anyone else's); the next frame it gets is
a ``dropped`` frame saying which sequence numbers it lost, followed by the newest ``modes``
and ``health`` frames it lost (:attr:`Fanout.latest`, stamped with the last lost ``seq``, so
the stream's numbers never go back and its table is current without reconnecting).
Publishing never awaits, so a stalled client can slow neither the worker nor the other
clients. A client that goes away (a closed tab) ends its sender quietly.
"""

from __future__ import annotations

import asyncio
import builtins
import logging
from collections import deque
from collections.abc import Awaitable, Callable, Mapping

from pydantic import BaseModel

from ..messages import DroppedMessage, dump
from .errors import LimitError

__all__ = ["Client", "Fanout"]

log = logging.getLogger("modescope.fanout")


class Client:
    """One subscriber: a bounded queue of ``(seq, text)`` and its drop bookkeeping."""

    def __init__(self, maxlen: int) -> None:
        self.queue: deque[tuple[int, str]] = deque()
        self.maxlen = maxlen
        self.ready = asyncio.Event()
        self.dropped = 0
        self.drop_first: int | None = None
        self.drop_last: int | None = None
        self.total_dropped = 0
        self.sent = 0
        self.closed = False

    def offer(self, seq: int, text: str) -> None:
        """Queue a frame, dropping the oldest when full."""
        if self.closed:
            return
        if len(self.queue) >= self.maxlen:
            old_seq, _ = self.queue.popleft()
            self.dropped += 1
            self.total_dropped += 1
            if self.drop_first is None:
                self.drop_first = old_seq
            self.drop_last = old_seq
        self.queue.append((seq, text))
        self.ready.set()

    def take(
        self, session: str, t: float, latest: Mapping[str, BaseModel] | None = None
    ) -> list[str]:
        """Everything queued, preceded by a ``dropped`` frame when frames were lost.

        ``latest`` maps a key to the newest published frame of its kind (each model's
        ``modes`` and ``health``); those among the lost frames follow the ``dropped`` frame,
        stamped with its ``seq`` (the last lost one), so the client's rows are current.
        """
        out: list[str] = []
        if self.dropped and self.drop_first is not None and self.drop_last is not None:
            first, last = self.drop_first, self.drop_last
            out.append(
                dump(
                    DroppedMessage(
                        seq=self.drop_last,
                        t=t,
                        session=session,
                        count=self.dropped,
                        first_seq=self.drop_first,
                        last_seq=self.drop_last,
                    )
                )
            )
            self.dropped = 0
            self.drop_first = self.drop_last = None
            for msg in (latest or {}).values():
                seq = int(getattr(msg, "seq", 0))
                if first <= seq <= last:
                    out.append(dump(msg.model_copy(update={"seq": last})))
        out.extend(text for _, text in self.queue)
        self.queue.clear()
        self.ready.clear()
        return out


class Fanout:
    """The clients of one session."""

    def __init__(self, session: str, *, max_clients: int, queue_frames: int) -> None:
        self.session = session
        self.max_clients = max_clients
        self.queue_frames = queue_frames
        self.clients: builtins.set[Client] = set()
        self.seq = 0
        self.t = 0.0
        self.latest: dict[str, BaseModel] = {}

    def add(self) -> Client:
        """Register a new client; LimitError when the session is full."""
        if len(self.clients) >= self.max_clients:
            raise LimitError(
                f"session {self.session} already has {self.max_clients} clients "
                "(MODESCOPE_MAX_CLIENTS_PER_SESSION)"
            )
        c = Client(self.queue_frames)
        self.clients.add(c)
        return c

    def remove(self, client: Client) -> None:
        """Forget a client."""
        client.closed = True
        self.clients.discard(client)

    def publish_text(self, text: str) -> None:
        """Offer an already serialised frame (its ``seq`` is ``self.seq``)."""
        for c in tuple(self.clients):
            c.offer(self.seq, text)

    def next_seq(self) -> int:
        """Advance and return the stream's sequence number."""
        self.seq += 1
        return self.seq

    async def pump(self, client: Client, send: Callable[[str], Awaitable[None]]) -> None:
        """Send ``client``'s frames as they come, until it is removed or ``send`` fails.

        A failed send means the client went away (a closed tab, a dropped connection):
        normal, so it ends the pump with a debug record, never an exception.
        """
        while not client.closed:
            await client.ready.wait()
            for text in client.take(self.session, self.t, self.latest):
                try:
                    await send(text)
                except Exception as exc:  # the websocket is gone, whatever the server says
                    log.debug("session %s: a client went away (%r)", self.session, exc)
                    client.closed = True
                    return
                client.sent += 1
