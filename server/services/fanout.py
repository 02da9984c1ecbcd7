"""Per-client fan-out: each websocket client has its own bounded queue and sender.

A frame is serialised once and offered to every client. A client whose queue is full
loses its oldest frames (never the newest, never anyone else's); the next frame it gets is
a ``dropped`` frame saying which sequence numbers it lost. Publishing never awaits, so a
stalled client can slow neither the worker nor the other clients.
"""

from __future__ import annotations

import asyncio
import builtins
from collections import deque
from collections.abc import Awaitable, Callable

from ..messages import DroppedMessage, dump
from .errors import LimitError

__all__ = ["Client", "Fanout"]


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

    def take(self, session: str, t: float) -> list[str]:
        """Everything queued, preceded by a ``dropped`` frame when frames were lost."""
        out: list[str] = []
        if self.dropped and self.drop_first is not None and self.drop_last is not None:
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
        """Send ``client``'s frames as they come, until it is removed or ``send`` fails."""
        while not client.closed:
            await client.ready.wait()
            for text in client.take(self.session, self.t):
                await send(text)
                client.sent += 1
