"""A bus hub: one RS-485 line shared by separate processes over TCP (``hexotica bus``).

Each TCP connection is one drop. Whatever a drop sends reaches every other drop (and itself
with ``echo``), so a master and slaves in separate processes share a line by opening
``socket://HOST:PORT`` (pyserial's URL, hence :func:`hexotica.devices.open_serial`).

- Unpaced (``baud`` None): bytes are relayed as they come, in arrival order.
- Paced (``baud``, or any ``faults``): the line is a :class:`~hexotica.devices.SimBus` on the
  hub's real clock, so bytes take their wire time, simultaneous senders collide, and the
  seeded faults apply. Without a baud, faults pace at 115200.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import os
import random
import socket
from collections.abc import Callable

from hexotica.devices import BusFaults, Drop, LinkClosed, SimBus
from hexotica.errors import HexoticaError

#: baud rate that faults pace at when no baud is given
FAULTS_BAUD = 115200
#: a drop whose socket buffers this much unsent data is too slow for the line and is dropped
WRITE_BUFFER_LIMIT = 1 << 20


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
                 on_change: Callable[[int, str], None] | None = None) -> None:
        if faults is not None and baud is None:
            baud = FAULTS_BAUD
        self.baud = baud
        self.echo = echo
        self.bus = (SimBus(baud, echo=echo, faults=faults, rng=random.Random(seed))
                    if baud is not None else None)
        self.on_change = on_change
        self.bytes_in = 0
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
            self._server = await asyncio.start_server(self._serve, host, port)
        except OSError as exc:
            # asyncio rewrites strerror into a long sentence; the errno's own text is the reason
            if isinstance(exc, socket.gaierror) or not exc.errno:
                reason = exc.strerror or str(exc)
            else:
                reason = os.strerror(exc.errno)
            raise HubError(f"cannot listen on {host}:{port}: {reason}") from None
        name = self._server.sockets[0].getsockname()
        self.address = (name[0], name[1])
        return self.address

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
        for writer in list(self._writers.values()):
            writer.close()  # each connection's reader sees EOF and its handler ends by itself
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
            writer.close()
            with contextlib.suppress(ConnectionError):
                await writer.wait_closed()
            self._tasks.discard(task)

    def _send(self, name: str, writer: asyncio.StreamWriter, data: bytes) -> None:
        if writer.transport.get_write_buffer_size() > WRITE_BUFFER_LIMIT:
            writer.close()  # a stalled reader must not grow the hub without bound
            return
        writer.write(data)

    async def _relay(self, name: str, reader: asyncio.StreamReader) -> None:
        while data := await reader.read(4096):
            self.bytes_in += len(data)
            for other, writer in list(self._writers.items()):
                if other != name or self.echo:
                    self._send(other, writer, data)

    async def _paced(self, name: str, reader: asyncio.StreamReader,
                     writer: asyncio.StreamWriter) -> None:
        assert self.bus is not None
        drop = self.bus.attach(name)
        out = asyncio.create_task(self._to_tcp(drop, name, writer))
        try:
            while data := await reader.read(4096):
                self.bytes_in += len(data)
                await drop.write(data)
        finally:
            out.cancel()
            await drop.close()
            with contextlib.suppress(asyncio.CancelledError):
                await out

    async def _to_tcp(self, drop: Drop, name: str, writer: asyncio.StreamWriter) -> None:
        with contextlib.suppress(LinkClosed):
            while True:
                self._send(name, writer, await drop.read())
