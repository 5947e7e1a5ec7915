"""Serial ports and pyserial URLs as a :class:`~hexotica.devices.streams.ByteStream`.

Theory of operation
-------------------
The only module of the project that imports ``serial_asyncio``. :func:`open_serial` opens the
port at once and synchronously, so a port that cannot be opened fails where it is named, with
one line (:class:`SerialPortError`: "cannot open PORT: reason"); the asyncio transport is
attached on first use, on whichever loop is running then.

- Anything ``serial.serial_for_url`` takes works: ``/dev/ttyUSB0``, a pty's ``/dev/pts/N``,
  ``socket://host:port`` (a ``hexotica bus`` hub), ``rfc2217://host:port``, ``loop://``.
- 8N1 at the given baud rate. ``rs485=True`` asks the kernel to drive the transmitter enable
  from RTS (``TIOCSRS485``); a port whose driver cannot (most USB adapters switch direction in
  hardware, ptys and URLs have no such thing) is opened without it and says so in
  :attr:`SerialStream.rs485`.
- ``echo=True`` declares that the line returns what we send (a two-wire adapter); those bytes
  are stripped from what we read (:class:`~hexotica.devices.streams.EchoFilter`).
- Ports without a file descriptor to wait on (``loop://``) are polled every millisecond.
"""

from __future__ import annotations

import asyncio
import contextlib
import re
import socket
import urllib.parse
from typing import Any

import serial
import serial_asyncio
from serial.rs485 import RS485Settings

from hexotica.devices.streams import EchoFilter, Inbox, LinkClosed, LinkError

#: poll period for ports that have no file descriptor (``loop://``)
POLL_PERIOD = 0.001


class SerialPortError(LinkError):
    """A serial port could not be opened or failed; the message names the port and the reason."""


def _reason(exc: BaseException) -> str:
    """The bare reason behind pyserial's "could not open port X: [Errno 2] ..." messages."""
    cause = exc.__context__
    if isinstance(cause, OSError) and cause.strerror:
        return cause.strerror
    if cause is not None and len(cause.args) == 2 and isinstance(cause.args[1], str):
        return cause.args[1]  # termios.error(errno, text)
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    text = str(exc.args[-1] if exc.args else exc)
    text = re.sub(r"^(?i:could not open port) .*?: ", "", text)
    return re.sub(r"^\[Errno -?\d+\] ", "", text) or type(exc).__name__


#: pyserial URL schemes that name a TCP endpoint, HOST:PORT
_NETWORK_SCHEMES = ("socket", "rfc2217")


def _network_url_problem(url: str) -> str | None:
    """Why a ``socket://`` or ``rfc2217://`` URL names no TCP endpoint, or None if it does.

    pyserial's own messages for these are a TypeError's text or its logging option list.
    """
    scheme, sep, rest = url.partition("://")
    if not sep or scheme.lower() not in _NETWORK_SCHEMES:
        return None
    expected = f"expected {scheme}://HOST:PORT with PORT 1..65535"
    try:
        parts = urllib.parse.urlsplit(url)
        port = parts.port
    except ValueError:  # a port that is not a number, or out of 0..65535
        return f"{expected}, got {rest!r}"
    if not parts.hostname or port is None or not 1 <= port <= 65535:
        return f"{expected}, got {rest!r}"
    return None


def _make_port(url: str, baudrate: int, rs485: bool) -> serial.SerialBase:
    port = serial.serial_for_url(url, baudrate=baudrate, bytesize=serial.EIGHTBITS,
                                 parity=serial.PARITY_NONE, stopbits=serial.STOPBITS_ONE,
                                 timeout=0, write_timeout=0, do_not_open=True)
    if rs485:
        port.rs485_mode = RS485Settings(rts_level_for_tx=True, rts_level_for_rx=False)
    port.open()
    sock = getattr(port, "_socket", None)  # socket:// does not disable Nagle; we want it off:
    if isinstance(sock, socket.socket):    # a frame must not wait for the previous one's ACK
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return port


def open_serial(url_or_path: str, baudrate: int, *, rs485: bool = False,
                echo: bool = False) -> SerialStream:
    """Open a port or pyserial URL, 8N1 at ``baudrate``; raises :class:`SerialPortError`."""
    if baudrate <= 0:
        raise SerialPortError(f"cannot open {url_or_path}: baud rate {baudrate} is not positive")
    problem = _network_url_problem(url_or_path)
    if problem is not None:
        raise SerialPortError(f"cannot open {url_or_path}: {problem}")
    rs485_on = rs485
    try:
        try:
            port = _make_port(url_or_path, baudrate, rs485)
        except ValueError as exc:
            if not (rs485 and "RS485" in str(exc)):
                raise
            port = _make_port(url_or_path, baudrate, False)  # no kernel RS-485 on this port
            rs485_on = False
    except (serial.SerialException, ValueError, OSError, TypeError) as exc:
        raise SerialPortError(f"cannot open {url_or_path}: {_reason(exc)}") from exc
    return SerialStream(port, url_or_path, rs485=rs485_on, echo=echo)


class _Receiver(asyncio.Protocol):
    def __init__(self, stream: SerialStream) -> None:
        self.stream = stream
        self.can_write = asyncio.Event()
        self.can_write.set()

    def data_received(self, data: bytes) -> None:
        self.stream._received(data)

    def connection_lost(self, exc: Exception | None) -> None:
        self.stream._lost(exc)
        self.can_write.set()

    def pause_writing(self) -> None:
        self.can_write.clear()

    def resume_writing(self) -> None:
        self.can_write.set()


class SerialStream:
    """An open serial port (see :func:`open_serial`)."""

    def __init__(self, port: serial.SerialBase, name: str, *, rs485: bool, echo: bool) -> None:
        self.port = port
        self.name = name
        #: True when the kernel drives the RS-485 transmitter enable for us
        self.rs485 = rs485
        self.echo = EchoFilter() if echo else None
        self._inbox = Inbox()
        self._receiver: _Receiver | None = None
        self._transport: Any = None
        self._poller: asyncio.Task[None] | None = None
        self._error: str | None = None
        self._closed = False

    def _attach(self) -> None:
        if self._receiver is not None or self._closed:
            return
        loop = asyncio.get_running_loop()
        self._receiver = _Receiver(self)
        try:
            self.port.fileno()
        except (OSError, AttributeError):
            # loop:// and friends: writes complete at once; a zero write timeout makes them fail
            self.port.write_timeout = None
            self._poller = loop.create_task(self._poll(), name=f"poll {self.name}")
        else:
            self._transport = serial_asyncio.SerialTransport(loop, self._receiver, self.port)

    async def _poll(self) -> None:
        while not self._closed:
            try:
                data = self.port.read(4096)  # timeout 0: whatever is there
            except serial.SerialException as exc:
                self._lost(exc)
                return
            if data:
                self._received(data)
            else:
                await asyncio.sleep(POLL_PERIOD)

    def _received(self, data: bytes) -> None:
        if self.echo is not None:
            data = self.echo.strip(data)
        self._inbox.put(data)

    def _lost(self, exc: BaseException | None) -> None:
        if exc is not None and self._error is None and not self._closed:
            self._error = f"{self.name}: {_reason(exc)}"
        self._inbox.close()

    async def read(self) -> bytes:
        self._attach()
        try:
            return await self._inbox.get()
        except LinkClosed:
            if self._error is not None:
                raise SerialPortError(self._error) from None
            raise LinkClosed(f"{self.name}: closed") from None

    async def write(self, data: bytes) -> None:
        self._attach()
        if self._closed or self._inbox.closed:
            raise LinkClosed(f"{self.name}: closed")
        if self.echo is not None:
            self.echo.sent(data)
        if self._transport is not None:
            self._transport.write(data)
            assert self._receiver is not None
            await self._receiver.can_write.wait()  # flow control: wait while the buffer is full
        else:
            try:
                self.port.write(data)
            except serial.SerialException as exc:
                self._lost(exc)
                raise SerialPortError(f"{self.name}: {_reason(exc)}") from exc
            await asyncio.sleep(0)

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._inbox.close()
        if self._transport is not None:
            self._transport.close()  # closes the port once its buffer is flushed
        else:
            if self._poller is not None:
                self._poller.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await self._poller
            self.port.close()
        await asyncio.sleep(0)

    def __repr__(self) -> str:
        return f"SerialStream({self.name!r}, {self.port.baudrate} baud)"
