"""Two slaves answering to one address: a watch on the master's byte stream that notices it.

Theory of operation
-------------------
A slave answers each copy of a request at most once (a retry it has seen is answered again,
from its seq cache, but a retry is a copy too). So for a transaction, the replies that carry its
``addr`` and ``seq`` never outnumber the copies the master wrote, however late they come, unless
a second slave answered. :class:`DuplicateWatch` wraps the master's
:class:`~hexotica.devices.ByteStream`, decodes both directions with its own
:class:`~hexotica.proto.Decoder`\\ s, counts copies and replies per ``(addr, seq)`` for the last
:data:`WINDOW` transactions, and counts every reply beyond the copies as a duplicate of that
address (``duplicates``), calling ``on_duplicate(addr)`` the first time for each address.

What it cannot see: two replies that overlap on the line collide and arrive as garbage, which
looks like noise (timeouts, CRC errors; on a SimBus, ``stats.collisions``). Two slaves with the
same address and the same turnaround on a paced line mostly collide; over the unpaced hub, or
where one answers a reply's wire time later than the other, both replies arrive and are counted.
The watch only reads: it changes no byte and no timing.
"""

from __future__ import annotations

from collections import Counter, OrderedDict
from collections.abc import Callable

from hexotica.devices import ByteStream
from hexotica.proto import Decoder

#: transactions remembered; a slave's seq repeats only after 256 requests to it
WINDOW = 64


class DuplicateWatch:
    """A :class:`~hexotica.devices.ByteStream` wrapper counting replies that no copy asked for."""

    def __init__(self, inner: ByteStream,
                 on_duplicate: Callable[[int], None] | None = None) -> None:
        self.inner = inner
        self.on_duplicate = on_duplicate
        #: per address, replies beyond the copies of their request that were sent
        self.duplicates: Counter[int] = Counter()
        self._out = Decoder()
        self._in = Decoder()
        #: (addr, seq) -> [copies written, replies heard]
        self._seen: OrderedDict[tuple[int, int], list[int]] = OrderedDict()

    async def read(self) -> bytes:
        data = await self.inner.read()
        for frame in self._in.feed(data):
            if not frame.reply:
                continue
            counts = self._seen.get((frame.addr, frame.seq))
            if counts is None:
                continue
            counts[1] += 1
            if counts[1] > counts[0]:
                first = frame.addr not in self.duplicates
                self.duplicates[frame.addr] += 1
                if first and self.on_duplicate is not None:
                    self.on_duplicate(frame.addr)
        return data

    async def write(self, data: bytes) -> None:
        for frame in self._out.feed(data):
            if frame.reply or frame.broadcast:
                continue
            key = (frame.addr, frame.seq)
            counts = self._seen.setdefault(key, [0, 0])
            counts[0] += 1
            self._seen.move_to_end(key)
            while len(self._seen) > WINDOW:
                self._seen.popitem(last=False)
        await self.inner.write(data)

    async def close(self) -> None:
        await self.inner.close()
