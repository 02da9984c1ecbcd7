"""Clocks: the real one, and a fake one that lets tests replay ten minutes in milliseconds."""

from __future__ import annotations

import asyncio
import time
from typing import Protocol

__all__ = ["Clock", "FakeClock", "SystemClock"]


class Clock(Protocol):
    """Monotonic seconds and an awaitable sleep."""

    def now(self) -> float:
        """Seconds on a monotonic scale."""
        ...

    async def sleep(self, seconds: float) -> None:
        """Wait ``seconds``."""
        ...


class SystemClock:
    """Wall-clock time (``time.monotonic``) and ``asyncio.sleep``."""

    def now(self) -> float:
        """Seconds on a monotonic scale."""
        return time.monotonic()

    async def sleep(self, seconds: float) -> None:
        """Wait ``seconds``."""
        await asyncio.sleep(seconds)


class FakeClock:
    """A clock whose ``sleep`` advances time at once (and lets other tasks run)."""

    def __init__(self, start_s: float = 0.0) -> None:
        self._t = float(start_s)

    def now(self) -> float:
        """Seconds on the fake scale."""
        return self._t

    def advance(self, seconds: float) -> None:
        """Move time forward by ``seconds``."""
        self._t += max(0.0, float(seconds))

    async def sleep(self, seconds: float) -> None:
        """Advance by ``seconds`` and yield to the event loop."""
        self.advance(seconds)
        await asyncio.sleep(0)
