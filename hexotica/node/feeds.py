"""The Robot's feeds: every consumer its own bounded queue, so a slow one never slows the robot.

A :class:`Feed` fans each item out to every consumer that iterates :meth:`Feed.items`; a
consumer that falls :data:`FEED_DEPTH` items behind loses the oldest. Putting costs nothing
while nobody listens (``bool(feed)`` says whether someone does, so that a snapshot is only
built for a listener). :meth:`Feed.close` ends every consumer's iteration.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from typing import Generic, TypeVar

T = TypeVar("T")

#: snapshots (or transactions) a feed holds for a consumer that has not read them
FEED_DEPTH = 256


class Feed(Generic[T]):
    """A bounded queue per consumer; the oldest item goes when a consumer falls behind."""

    def __init__(self) -> None:
        self.queues: list[asyncio.Queue[T | None]] = []
        self.closed = False

    def __bool__(self) -> bool:
        return bool(self.queues)

    def put(self, item: T) -> None:
        for q in self.queues:
            if q.full():
                q.get_nowait()
            q.put_nowait(item)

    def close(self) -> None:
        self.closed = True
        for q in self.queues:
            if q.full():
                q.get_nowait()
            q.put_nowait(None)

    async def items(self) -> AsyncIterator[T]:
        if self.closed:
            return
        q: asyncio.Queue[T | None] = asyncio.Queue(FEED_DEPTH)
        self.queues.append(q)
        try:
            while (item := await q.get()) is not None:
                yield item
        finally:
            self.queues.remove(q)
