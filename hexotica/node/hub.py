"""A bus hub: one RS-485 line shared by separate processes over TCP (``hexotica bus``).

Each TCP connection is one drop. Whatever a drop sends reaches every other drop (and itself
with ``echo``), so a master and slaves in separate processes share a line by opening
``socket://HOST:PORT`` (pyserial's URL, hence :func:`hexotica.devices.open_serial`).

- Unpaced (``baud`` None): bytes are relayed as they come, in arrival order.
- Paced (``baud``, or any ``faults``): the line is a :class:`~hexotica.devices.SimBus` on the
  hub's real clock, so bytes take their wire time, simultaneous senders collide, and the
  seeded faults apply. Without a baud, faults pace at 115200.

Bad drops are slowed, not obeyed (every bound below is a module constant):

- Backpressure. Unpaced, a sender is not read while some drop's buffer is over
  :data:`WRITE_BUFFER_LIMIT`, so TCP slows the babbler to its slowest reader (the slow drop
  used to be the one dropped). Paced, a drop may queue :data:`PACED_BACKLOG` bytes on its
  UART and no more; the rest waits in TCP, whose receive buffer the hub keeps small. A drop
  that keeps its UART full for :data:`BABBLE_TIME` is babbling: what it sends beyond the
  backlog is then discarded (a UART overrun, counted in ``overrun``), so that when it leaves,
  the megabytes its kernel had accepted do not jam the line after it.
- A drop that leaves stops driving the line after its current byte (SimBus withdraws what
  its UART had queued).
- A drop that leaves a full buffer undrained for ``stall`` seconds (:data:`STALL_TIMEOUT`) has
  stopped reading: it is dropped (``stalled``), and the line goes on.
- Connections are aborted, never closed, when a drop leaves or the hub stops: ``close()``
  flushes first, and a drop that stopped reading never lets it (the hub ignored SIGTERM).
  Nothing is written to a connection already closing (asyncio logs a line per such write).
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import os
import socket
from collections.abc import Callable

from hexotica.devices import BusFaults, Drop, LinkClosed, SimBus, seeds
from hexotica.errors import HexoticaError

#: baud rate that faults pace at when no baud is given
FAULTS_BAUD = 115200
#: bytes read from a drop at a time (paced: a few frames; the line takes its time anyway)
READ_CHUNK = 4096
PACED_READ_CHUNK = 512
#: a drop's StreamReader stops reading its socket at twice this many buffered bytes
READ_LIMIT = 4096
#: paced: the receive buffer asked of the kernel for each drop, so that what a flooding drop
#: has in flight (and still reaches the line after it left) stays small
PACED_RCVBUF = 4096
#: paced: bytes a drop's UART may have queued before the hub stops reading from it
PACED_BACKLOG = 512
#: paced: seconds a drop may keep its UART full (held back all along) before it counts as
#: babbling: from then on what it sends beyond PACED_BACKLOG is discarded (a UART overrun) and
#: read at once, so that a babbler that leaves frees the line at once. Held back, it would not:
#: a sender's kernel keeps megabytes it accepted before the hub stopped reading, and delivers
#: them after the sender has closed (3 MB: 4 minutes of line time at 115200 baud).
BABBLE_TIME = 1.0
#: paced: a babbling drop is one again once its UART has been empty this long
BABBLE_QUIET = 0.1
#: bytes buffered towards one drop before the senders wait for it (the write buffer's high mark)
WRITE_BUFFER_LIMIT = 1 << 20
#: seconds a drop may leave a full buffer undrained before it counts as stalled and is dropped
STALL_TIMEOUT = 10.0

class HubError(HexoticaError):
    """The hub could not start (the address is taken, the host does not resolve...)."""


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class Hub:
    """The hub's state: its server, its connections, and the line they share."""

    def __init__(self, *, baud: int | None = None, faults: BusFaults | None = None,
                 echo: bool = False, seed: int = 0,
                 on_change: Callable[[int, str], None] | None = None,
                 stall: float = STALL_TIMEOUT) -> None:
        if faults is not None and baud is None:
            baud = FAULTS_BAUD
        self.baud = baud
        self.echo = echo
        self.bus = (SimBus(baud, echo=echo, faults=faults, rng=seeds.stream(seed, "bus"))
                    if baud is not None else None)
        self.on_change = on_change
        self.stall = stall
        self.bytes_in = 0
        #: drops dropped because they left a full buffer undrained for ``stall`` seconds
        self.stalled = 0
        #: paced: bytes of babbling drops discarded (see BABBLE_TIME)
        self.overrun = 0
        self._writers: dict[str, asyncio.StreamWriter] = {}
        self._tasks: set[asyncio.Task[None]] = set()
        self._server: asyncio.Server | None = None
        self._serial = 0
        self.address: tuple[str, int] = ("", 0)

    @property
    def drop_count(self) -> int:
        return len(self._writers)

    async def start(self, host: str, port: int) -> tuple[str, int]:
        try:
            self._server = await asyncio.start_server(self._serve, host, port, limit=READ_LIMIT)
        except OSError as exc:
            # asyncio rewrites strerror into a long sentence; the errno's own text is the reason
            if isinstance(exc, socket.gaierror) or not exc.errno:
                reason = exc.strerror or str(exc)
            else:
                reason = os.strerror(exc.errno)
            raise HubError(f"cannot listen on {host}:{port}: {reason}") from None
        if self.bus is not None:  # set before accept: the window is agreed in the handshake
            for sock in self._server.sockets:
                with contextlib.suppress(OSError):
                    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, PACED_RCVBUF)
        name = self._server.sockets[0].getsockname()
        self.address = (name[0], name[1])
        return self.address

    async def close(self) -> None:
        """Stop listening and drop every connection now.

        Aborted, not closed: ``close()`` would flush what is buffered first, and a drop that
        stopped reading never lets it drain (the hub then ignored SIGTERM).
        """
        if self._server is not None:
            self._server.close()
        for writer in list(self._writers.values()):
            writer.transport.abort()  # each connection's reader sees the loss, its handler ends
        if self._tasks:
            # Not cancelled: asyncio's stream server logs a cancelled handler as an error.
            await asyncio.wait(list(self._tasks), timeout=5.0)
        if self._server is not None:
            await self._server.wait_closed()
        if self.bus is not None:
            self.bus.close()

    def _changed(self, what: str) -> None:
        if self.on_change is not None:
            self.on_change(self.drop_count, what)

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._tasks.add(task)
        peer = writer.get_extra_info("peername")
        self._serial += 1
        name = f"{peer[0]}:{peer[1]}" if peer else f"drop{self._serial}"
        writer.transport.set_write_buffer_limits(high=WRITE_BUFFER_LIMIT)
        self._writers[name] = writer
        self._changed(f"+{name}")
        try:
            if self.bus is None:
                await self._relay(name, reader)
            else:
                await self._paced(name, reader, writer)
        except (ConnectionError, LinkClosed):
            pass
        finally:
            del self._writers[name]
            # Reported before awaiting anything: drops that leave together would otherwise all
            # be gone from _writers before the first report, and the counts would be wrong.
            self._changed(f"-{name}")
            # The drop left (or was dropped): nothing buffered for it matters any more, and
            # close() would wait for a buffer that a drop which stopped reading never drains.
            writer.transport.abort()
            self._tasks.discard(task)

    def _write(self, writer: asyncio.StreamWriter, data: bytes) -> bool:
        """Queue ``data`` for a drop; True when its buffer is over the limit (wait for it).

        A connection already closing is skipped: asyncio logs "socket.send() raised exception."
        for every write to a lost connection (50,000 lines in 20 s of connect/close churn).
        """
        transport = writer.transport
        if transport.is_closing():
            return False
        writer.write(data)
        return transport.get_write_buffer_size() > WRITE_BUFFER_LIMIT

    async def _wait_for(self, name: str, writer: asyncio.StreamWriter) -> None:
        """Backpressure: wait until ``name`` has taken most of its buffer, or drop it stalled."""
        try:
            await asyncio.wait_for(writer.drain(), self.stall)
        except TimeoutError:
            self.stalled += 1
            writer.transport.abort()  # its handler ends and reports it
        except ConnectionError:
            pass

    async def _relay(self, name: str, reader: asyncio.StreamReader) -> None:
        # Unpaced, the line is as fast as its slowest reader: while a drop's buffer is over the
        # limit the sender is not read (TCP then slows it), rather than the slow drop dropped.
        while data := await reader.read(READ_CHUNK):
            self.bytes_in += len(data)
            full = [(other, writer) for other, writer in list(self._writers.items())
                    if (other != name or self.echo) and self._write(writer, data)]
            for other, writer in full:
                await self._wait_for(other, writer)

    async def _paced(self, name: str, reader: asyncio.StreamReader,
                     writer: asyncio.StreamWriter) -> None:
        assert self.bus is not None
        bus = self.bus
        drop = bus.attach(name)
        out = asyncio.create_task(self._to_tcp(drop, name, writer))
        backlog = bus.timing.wire_time(PACED_BACKLOG)
        full_since: float | None = None  # since when the drop has kept its UART full
        babbling = False
        try:
            while data := await reader.read(READ_CHUNK if babbling else PACED_READ_CHUNK):
                self.bytes_in += len(data)
                now = bus.time()
                if full_since is not None and drop.tx_end < now - BABBLE_QUIET:
                    full_since, babbling = None, False  # it went quiet: an ordinary drop again
                if babbling and drop.tx_end - now > backlog:
                    self.overrun += len(data)  # its UART overruns
                    continue
                await drop.write(data)
                # Backpressure: a drop may not queue more on its UART than PACED_BACKLOG bytes;
                # the rest waits in TCP (a 50 MB flood used to be read at once and jammed the
                # line for 72 minutes after its sender left).
                ahead = drop.tx_end - bus.time() - backlog
                if ahead <= 0 or babbling:
                    continue
                if full_since is None:
                    full_since = now
                babbling = now - full_since > BABBLE_TIME
                if not babbling:
                    await asyncio.sleep(ahead)
        finally:
            out.cancel()
            await drop.close()
            with contextlib.suppress(asyncio.CancelledError):
                await out

    async def _to_tcp(self, drop: Drop, name: str, writer: asyncio.StreamWriter) -> None:
        with contextlib.suppress(LinkClosed):
            while True:
                if self._write(writer, await drop.read()):
                    # The line does not wait for a slow reader; what it hears meanwhile gathers
                    # in the drop's inbox (at most the stall timeout's worth of line time).
                    await self._wait_for(name, writer)
