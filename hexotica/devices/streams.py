"""The byte-stream seam that nodes talk over, and an in-memory null modem.

Theory of operation
-------------------
A node (master or slave) needs three things from its link: ``read()`` some bytes, ``write()``
one frame, ``close()``. Serial ports (:mod:`hexotica.devices.serial_port`), drops on the
simulated bus (:mod:`hexotica.devices.simbus`) and :func:`stream_pair` all give exactly that, so
node code never knows which one it has.

Reads return whatever has arrived (at least one byte), not frames: framing is the protocol's
job. After ``close()`` (either end, for a pair) reads drain what had already arrived, then
raise :class:`LinkClosed`; writes raise :class:`LinkClosed` at once.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Protocol, runtime_checkable

from hexotica.errors import HexoticaError


class LinkError(HexoticaError):
    """A byte link failed."""


class LinkClosed(LinkError):
    """The link is closed (by us or the peer); no more bytes will come."""


@runtime_checkable
class ByteStream(Protocol):
    """What the nodes talk over."""

    async def read(self) -> bytes:
        """Some bytes (at least one); raises :class:`LinkClosed` once closed and drained."""
        ...

    async def write(self, data: bytes) -> None:
        """Send ``data``; one frame is one write call."""
        ...

    async def close(self) -> None:
        """Close the link; idempotent."""
        ...


@runtime_checkable
class CallbackStream(ByteStream, Protocol):
    """The optional fast path of an in-process stream (a simulated bus drop,
    :class:`~hexotica.devices.simbus.Drop`): each delivery handed to a callback as it arrives,
    and bytes put on the line from plain code, with no task wake-up. A node that finds it uses
    it by name; any other :class:`ByteStream` is read with ``await read()``."""

    def set_receiver(self, on_data: Callable[[bytes], None] | None,
                     on_close: Callable[[], None] | None = None) -> None:
        """Hand every delivery to ``on_data`` (None: back to :meth:`read`); ``on_close()``
        once if the stream closes meanwhile."""
        ...

    def send(self, data: bytes) -> None:
        """Put ``data`` on the line now (``write`` without the yield)."""
        ...


@runtime_checkable
class StampedStream(ByteStream, Protocol):
    """A stream that knows when its last bytes arrived: ``rx_time``, on the loop's clock (a
    UART's receive timestamp; a simulated drop's last stop bit), for a slave to count its
    turnaround from rather than from when its code got to run."""

    rx_time: float


class Inbox:
    """A receive buffer with a waiter: the common half of every in-process stream.

    Not a ``asyncio.Queue`` of chunks: a reader takes everything that has arrived in one go,
    which keeps a busy reader at one wake-up per burst rather than per write.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._event = asyncio.Event()
        self.closed = False

    def put(self, data: bytes) -> None:
        if self.closed or not data:
            return
        self._buf += data
        self._event.set()

    def close(self) -> None:
        self.closed = True
        self._event.set()

    def pending(self) -> int:
        """Bytes that arrived and were not read yet."""
        return len(self._buf)

    def take(self) -> bytes:
        """Everything that arrived and was not read yet (maybe nothing), without waiting."""
        data = bytes(self._buf)
        self._buf.clear()
        return data

    async def get(self) -> bytes:
        while not self._buf:
            if self.closed:
                raise LinkClosed("link closed")
            self._event.clear()
            await self._event.wait()
        data = bytes(self._buf)
        self._buf.clear()
        return data


class MemoryStream:
    """One end of :func:`stream_pair`."""

    def __init__(self, name: str) -> None:
        self.name = name
        self._inbox = Inbox()
        self._peer: MemoryStream | None = None
        #: bytes written by this end
        self.bytes_written = 0

    async def read(self) -> bytes:
        return await self._inbox.get()

    async def write(self, data: bytes) -> None:
        if self._inbox.closed or self._peer is None:
            raise LinkClosed(f"{self.name}: link closed")
        self.bytes_written += len(data)
        self._peer._inbox.put(bytes(data))
        # A write is a scheduling point, as a real transport's drain() would be.
        await asyncio.sleep(0)

    async def close(self) -> None:
        self._inbox.close()
        if self._peer is not None:
            self._peer._inbox.close()

    def __repr__(self) -> str:
        return f"MemoryStream({self.name!r})"


def stream_pair(names: tuple[str, str] = ("a", "b")) -> tuple[MemoryStream, MemoryStream]:
    """Two connected in-memory ends (a null modem): what one writes the other reads, instantly."""
    a, b = MemoryStream(names[0]), MemoryStream(names[1])
    a._peer, b._peer = b, a
    return a, b


class EchoFilter:
    """Drops the bytes we just wrote when a two-wire line hands them back (local echo).

    A two-wire RS-485 adapter hears its own transmitter. :meth:`sent` records what went out;
    :meth:`strip` removes it from the head of what comes in, byte for byte, once the whole of it
    has come back. Bytes that match only so far are held back, not dropped: the first byte that
    differs (a collision garbled the echo, or the adapter does not echo at all) ends the
    expectation, and the held bytes and everything after them are delivered. A reply shares its
    first bytes with the request (the delimiter, at least), so stripping a matching prefix
    would cut the head off every reply on a line that does not echo; better a garbage byte to
    the decoder, which resynchronises, than a swallowed reply.
    """

    #: the most bytes kept waiting for their echo (a line that never echoes must not grow this)
    LIMIT = 4096

    def __init__(self) -> None:
        self._expected = bytearray()
        #: bytes that matched the head of the expectation so far, not yet known to be the echo
        self._held = bytearray()
        #: echo bytes removed so far
        self.stripped = 0
        #: times an expected echo failed to match
        self.mismatches = 0

    def sent(self, data: bytes) -> None:
        self._expected += data
        if len(self._expected) > self.LIMIT:
            del self._expected[: len(self._expected) - self.LIMIT]

    def strip(self, data: bytes) -> bytes:
        exp = self._expected
        if not exp:
            return data
        n = 0
        limit = min(len(data), len(exp))
        while n < limit and data[n] == exp[n]:
            n += 1
        held = self._held
        if n == len(exp):  # the whole of what we sent came back: it was the echo
            self.stripped += len(held) + n
            held.clear()
            exp.clear()
            return data[n:]
        if n == len(data):  # all of it matches so far: hold it until the rest decides
            held += data
            del exp[:n]
            return b""
        # a byte differs: the echo is not coming back as sent (or at all); deliver what was held
        self.mismatches += 1
        out = bytes(held) + data
        held.clear()
        exp.clear()
        return out


class EchoSuppressed:
    """A :class:`ByteStream` wrapper that strips our own echo (see :class:`EchoFilter`)."""

    def __init__(self, inner: ByteStream) -> None:
        self.inner = inner
        self.echo = EchoFilter()

    async def read(self) -> bytes:
        while True:
            data = self.echo.strip(await self.inner.read())
            if data:
                return data

    async def write(self, data: bytes) -> None:
        self.echo.sent(data)
        await self.inner.write(data)

    async def close(self) -> None:
        await self.inner.close()
