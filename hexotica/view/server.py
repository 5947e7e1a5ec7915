"""The live view: a web page and its websocket, served from the engine's own event loop.

Theory of operation
-------------------
:class:`ViewServer` is an aiohttp application on the running loop (no thread, no second
process). It serves ``/`` (the page), ``/static/view.js`` and ``/static/view.css`` (the
package's own files: nothing is fetched from the internet) and the websocket ``/ws``. One
*pump* task reads the feed (``Robot.telemetry()`` live, or a :class:`~hexotica.view.replay.
Replay`), keeps the :class:`~hexotica.view.frames.History` and, at most ``rate`` times a
second, encodes the newest snapshot once and hands the same text to every page. Each page has
its own writer task and holds only the newest frame: a slow page skips frames; it never slows
the pump, and the pump (whose queue is the robot's, bounded) never slows the robot.

What a page sends (JSON objects) is executed here, in order, one at a time: live, ``{"type":
"key", "key": K}`` (a key of :data:`hexotica.node.teleop.KEYS` or a browser key name) or
``{"type": "action", "action": A}`` (an :class:`~hexotica.node.teleop.Action` value), turned
by a :class:`~hexotica.node.teleop.Teleop` into ``Robot.drive`` / ``change_gait`` / ``stop``,
exactly as ``hexotica drive`` does; the Teleop starts from the robot's own command and gait each
time, so the page and a terminal can steer the same robot. ``quit`` is refused: the page cannot
end the run. For a replay: play, pause, toggle, seek, speed.

Security (a web page on another site must not be able to drive the robot):

- The default address is loopback (127.0.0.1).
- ``/ws`` refuses (403) a handshake whose ``Origin`` is not the page's own
  (``http://`` + the ``Host`` it was asked for), and one without an ``Origin``.
- Every request must carry a ``Host`` header (400 otherwise, and no traceback: a request the
  client got wrong is logged at debug level only). On a loopback address the ``Host`` must name
  a loopback host, by the same rule as :func:`is_loopback` (localhost, any 127.x.y.z, [::1];
  any port, for a tunnel): a foreign name that resolves to 127.0.0.1 (DNS rebinding) gets 403.
- On any other address a token is required (one is made unless given): ``/`` and ``/ws`` refuse
  a request without ``?token=...``; :attr:`ViewServer.url` carries it, for the command to print.

What a page sends cannot hold up the robot on the same loop: a page's messages are read at most
``MESSAGES_PER_TURN`` at a time before the handler yields to the loop, and a page that sends
faster than ``MESSAGE_RATE`` a second (beyond a burst of ``MESSAGE_BURST``: a person at the
keys, with auto-repeat, sends tens a second) is closed with code 1008, "too many messages".
Leaving the server is bounded too: each page gets ``CLOSE_TIMEOUT`` seconds to take its close
frame, then its connection is cut (a page that stopped reading, its socket buffer full, would
otherwise hold the close for ever).
"""

from __future__ import annotations

import asyncio
import hmac
import ipaddress
import json
import logging
import secrets
from collections import deque
from collections.abc import AsyncIterator, Awaitable, Callable
from importlib import resources
from typing import Any, Protocol

from aiohttp import WSCloseCode, WSMsgType, web
from aiohttp.http_exceptions import HttpProcessingError

from hexotica.control.body import Twist
from hexotica.control.description import RobotDescription
from hexotica.control.posing import BodyPose
from hexotica.control.steer import Limits, Steering
from hexotica.errors import HexoticaError
from hexotica.node.telemetry import Snapshot, as_dict
from hexotica.node.teleop import Action, Command, Teleop, within
from hexotica.view.frames import Framer, History
from hexotica.view.replay import Replay, Rewind

log = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
#: frames a second sent to each page, at most
DEFAULT_RATE = 25.0
#: a page's messages handled one after another before the handler yields to the loop
MESSAGES_PER_TURN = 8
#: messages a second a page may send, sustained, and the burst it may send at once
MESSAGE_RATE = 50.0
MESSAGE_BURST = 100.0
#: seconds a page has to take its close frame when the view closes (then it is cut off)
CLOSE_TIMEOUT = 2.0
_LOOPBACK_NAMES = {"localhost", "127.0.0.1", "::1", "[::1]"}
_STATIC = {"view.js": "application/javascript", "view.css": "text/css"}
_HEADERS = {
    # the page loads only its own script and style and talks only to its own websocket
    "Content-Security-Policy": "default-src 'none'; script-src 'self'; style-src 'self'; "
    "img-src 'self' data:; connect-src 'self'; frame-ancestors 'none'; base-uri 'none'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
}


class ViewError(HexoticaError):
    """The view could not start (the address is taken, not an address of this machine)."""


class LiveRobot(Protocol):
    """What the view uses of a :class:`hexotica.Robot`."""

    @property
    def desc(self) -> RobotDescription: ...
    @property
    def command(self) -> Twist: ...
    @property
    def gait(self) -> str: ...
    def telemetry(self) -> AsyncIterator[Snapshot]: ...
    async def drive(self, vx: float, vy: float, wz: float) -> None: ...
    @property
    def steering(self) -> Steering: ...
    @property
    def limits(self) -> Limits: ...
    async def change_gait(self, name: str) -> None: ...
    async def stop(self) -> None: ...
    @property
    def body_pose(self) -> BodyPose | None: ...
    async def pose_body(self, x: float = 0.0, y: float = 0.0, z: float = 0.0,
                        yaw: float = 0.0) -> None: ...


def parse_address(text: str, *, default_host: str = DEFAULT_HOST) -> tuple[str, int]:
    """``[HOST:]PORT`` -> (host, port); an IPv6 host in brackets (``[::1]:8765``). Port 0: any
    free port. ValueError, saying what is wrong, for anything else."""
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = default_host, text
    elif host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    elif ":" in host:
        raise ValueError(f"{text!r}: write an IPv6 address in brackets, [::1]:8765")
    if not host:
        raise ValueError(f"{text!r}: empty host before ':'")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"{text!r}: the port must be a number, 0..65535") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"{text!r}: the port must be 0..65535")
    return host, port


def is_loopback(host: str) -> bool:
    """True for localhost and a loopback address (127.0.0.0/8, ::1, ::ffff:127.x.y.z), with or
    without brackets."""
    if host in _LOOPBACK_NAMES:
        return True
    try:
        ip = ipaddress.ip_address(host.strip("[]"))
    except ValueError:
        return False
    mapped = ip.ipv4_mapped if isinstance(ip, ipaddress.IPv6Address) else None
    return ip.is_loopback or (mapped is not None and mapped.is_loopback)


class _ClientErrors(logging.Filter):
    """aiohttp logs a request it could not parse (no Host header, a bad request line) with a
    traceback at ERROR; it answered 400 already, and the mistake is the client's: kept at debug
    level, without the traceback."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if isinstance(exc, HttpProcessingError) and 400 <= (exc.code or 0) < 500:
            log.debug("view: bad request answered %s: %s", exc.code, exc.message)
            return False
        return True


_http_log = logging.getLogger(f"{__name__}.http")
_http_log.addFilter(_ClientErrors())


class _LiveFeed:
    mode = "live"

    def __init__(self, robot: LiveRobot) -> None:
        self.robot = robot
        self.desc = robot.desc
        self.teleop = Teleop()

    def hello(self) -> dict[str, Any]:
        return {}

    def status(self) -> dict[str, Any] | None:
        return None

    def items(self) -> AsyncIterator[Snapshot | Rewind]:
        return self.robot.telemetry()

    async def command(self, msg: dict[str, Any]) -> dict[str, Any]:
        robot, teleop = self.robot, self.teleop
        teleop.twist, teleop.gait, teleop.pose = robot.command, robot.gait, robot.body_pose
        kind = msg.get("type")
        if kind == "key":
            cmd = teleop.key(str(msg.get("key")))
        elif kind == "action":
            cmd = teleop.act(Action(str(msg.get("action"))))
        else:
            raise ValueError(f"the live view takes key or action, not {kind!r}")
        if cmd is None:
            return {"type": "ack", "command": None}
        cmd, limit = within(cmd, robot.command, robot.steering, robot.limits)
        if cmd.kind == "drive":
            await robot.drive(cmd.twist.vx, cmd.twist.vy, cmd.twist.wz)
        elif cmd.kind == "gait":
            await robot.change_gait(cmd.gait)
        elif cmd.kind == "stop":
            await robot.stop()
        elif cmd.kind == "pose":
            await robot.pose_body(cmd.pose.x, cmd.pose.y, cmd.pose.z, cmd.pose.yaw)
        else:
            raise ValueError("quit is the terminal's: the page cannot end the run")
        ack: dict[str, Any] = {"type": "ack", "command": _command(cmd)}
        if limit is not None:  # a key past the envelope drives at its edge
            ack["limit"] = limit
        return ack


def _command(cmd: Command) -> dict[str, Any]:
    out: dict[str, Any] = {"kind": cmd.kind}
    if cmd.kind == "drive":
        out["twist"] = as_dict(cmd.twist)
    if cmd.kind == "gait":
        out["gait"] = cmd.gait
    if cmd.kind == "pose":
        out["pose"] = as_dict(cmd.pose)
    return out


class _Page:
    """One connected page: its websocket, the newest frame not yet sent, other messages, and
    what it may still send (a token bucket of ``MESSAGE_BURST`` at ``MESSAGE_RATE``)."""

    def __init__(self, ws: web.WebSocketResponse, request: web.Request) -> None:
        self.ws = ws
        self.transport = request.transport
        self.frame: str | None = None
        self.out: deque[str] = deque(maxlen=64)
        self.wake = asyncio.Event()
        self.allowance = MESSAGE_BURST
        self.checked = asyncio.get_running_loop().time()

    def may_send(self, now: float) -> bool:
        """Take one message from the page's allowance; False when it has none left."""
        self.allowance = min(MESSAGE_BURST,
                             self.allowance + (now - self.checked) * MESSAGE_RATE) - 1.0
        self.checked = now
        return self.allowance >= 0.0

    async def close(self, code: int = WSCloseCode.GOING_AWAY, message: bytes = b"") -> None:
        """Close the websocket; a page that does not take the close frame within
        ``CLOSE_TIMEOUT`` seconds is cut off."""
        try:
            async with asyncio.timeout(CLOSE_TIMEOUT):
                await self.ws.close(code=code, message=message)
        except TimeoutError:
            # (a transport closed with a full buffer would still wait for the page: abort)
            log.debug("view: a page did not take its close frame; cut off")
            if self.transport is not None:
                self.transport.abort()

    def send(self, text: str) -> None:
        self.out.append(text)
        self.wake.set()

    async def write(self) -> None:
        while not self.ws.closed:
            await self.wake.wait()
            self.wake.clear()
            while self.out:
                await self.ws.send_str(self.out.popleft())
            if self.frame is not None:
                text, self.frame = self.frame, None
                await self.ws.send_str(text)


class ViewServer:
    """The view of ``source`` (a live robot, or a :class:`Replay`) at http://host:port/.

    Use as ``async with ViewServer(robot, host, port) as view: ...``; :attr:`url` is the address
    to open (with the token, if one is needed: print it). Port 0 takes any free port
    (:attr:`port` says which). ``token``: required of every page; default none on a loopback
    host, a fresh random one on any other. ``rate``: frames a second per page, at most.
    Entering raises :class:`ViewError` when the address cannot be bound. Leaving closes every
    page; an exception of the pump (a bug) is raised there.
    """

    def __init__(self, source: LiveRobot | Replay, host: str = DEFAULT_HOST,
                 port: int = DEFAULT_PORT, *, token: str | None = None,
                 rate: float = DEFAULT_RATE) -> None:
        self.feed: _LiveFeed | Replay = source if isinstance(source, Replay) else _LiveFeed(source)
        self.host = host
        self.port = port
        self.loopback = is_loopback(host)
        self.token = token if token is not None or self.loopback else secrets.token_urlsafe(16)
        self.rate = rate
        self.framer = Framer(self.feed.desc)
        self.history = History()
        self.pages: set[_Page] = set()
        #: frames encoded (each sent to every page then connected)
        self.frames = 0
        self.latest: Snapshot | None = None
        self._latest_text: str | None = None
        self._last_sent = -1e9
        self._flush: asyncio.TimerHandle | None = None
        self._runner: web.AppRunner | None = None
        self._pump: asyncio.Task[None] | None = None
        self._lock = asyncio.Lock()

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        if host in ("0.0.0.0", "[::]"):
            import socket

            host = socket.gethostname()
        query = f"?token={self.token}" if self.token else ""
        return f"http://{host}:{self.port}/{query}"

    async def __aenter__(self) -> ViewServer:
        app = web.Application(middlewares=[self._check_host])
        app.router.add_get("/", self._index)
        app.router.add_get("/static/{name}", self._static)
        app.router.add_get("/ws", self._websocket)
        self._runner = web.AppRunner(app, access_log=None, handle_signals=False,
                                     shutdown_timeout=CLOSE_TIMEOUT, logger=_http_log)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port)
        try:
            await site.start()
        except OSError as exc:
            await self._runner.cleanup()
            raise ViewError(f"cannot serve the view on {self.host}:{self.port}: "
                            f"{exc.strerror or exc}") from None
        if self.port == 0 and self._runner.addresses:
            self.port = int(self._runner.addresses[0][1])
        self._pump = asyncio.create_task(self._run_pump(), name="view pump")
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        pump, self._pump = self._pump, None
        if pump is not None:
            pump.cancel()
            await asyncio.wait([pump])
        if self._flush is not None:
            self._flush.cancel()
        if self.pages:  # at once, each bounded: a stuck page does not hold up the others
            await asyncio.gather(*(page.close() for page in list(self.pages)))
        if self._runner is not None:
            await self._runner.cleanup()
        failed = None if pump is None or pump.cancelled() else pump.exception()
        if failed is not None:
            raise failed

    # -- the feed -----------------------------------------------------------------------------

    async def _run_pump(self) -> None:
        async for item in self.feed.items():
            if isinstance(item, Rewind):
                self.history.clear()
                for snap in item.snapshots:
                    self.history.add(snap)
                self._broadcast(json.dumps(self.history.message()))
                self.latest = item.snapshots[-1] if item.snapshots else None
                self._send_latest()
                continue
            self.history.add(item)
            self.latest = item
            loop = asyncio.get_running_loop()
            # (a tenth of slack: snapshots come on the robot's ticks, which jitter)
            if loop.time() - self._last_sent >= 0.9 / self.rate:
                self._send_latest()
            elif self._flush is None:
                # the newest snapshot goes out even if no other follows it
                self._flush = loop.call_at(self._last_sent + 1.0 / self.rate, self._send_latest)
        self._broadcast(json.dumps({"type": "end"}))

    def _encode_latest(self) -> str | None:
        if self.latest is None:
            return None
        status = self.feed.status()
        extra = {} if status is None else {"replay": status}
        return json.dumps(self.framer.frame(self.latest, self.history.twists, **extra),
                          separators=(",", ":"))

    def _send_latest(self) -> None:
        if self._flush is not None:  # sent now: the pending flush would send it twice
            self._flush.cancel()
            self._flush = None
        self._last_sent = asyncio.get_running_loop().time()
        if not self.pages:
            self._latest_text = None
            return
        text = self._latest_text = self._encode_latest()
        if text is None:
            return
        self.frames += 1
        for page in self.pages:
            page.frame = text
            page.wake.set()

    def _broadcast(self, text: str) -> None:
        for page in self.pages:
            page.send(text)

    # -- HTTP ---------------------------------------------------------------------------------

    @web.middleware
    async def _check_host(self, request: web.Request,
                          handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
                          ) -> web.StreamResponse:
        host = request.headers.get("Host")
        if not host:  # (HTTP/1.0 allows none; aiohttp would use our own address instead)
            return web.Response(status=400, text="a request must name its Host\n")
        if self.loopback:
            # the name only: a tunnel (ssh -L 9000:127.0.0.1:8765) may change the port
            name, sep, port = host.rpartition(":")
            if not sep or not port.isdigit():
                name = host
            if not is_loopback(name):
                return web.Response(status=403, text="the view answers only to a loopback Host\n")
        return await handler(request)

    def _token_ok(self, request: web.Request) -> bool:
        if self.token is None:
            return True
        given = request.query.get("token", "")
        return hmac.compare_digest(given.encode(), self.token.encode())

    async def _index(self, request: web.Request) -> web.Response:
        if not self._token_ok(request):
            return web.Response(status=403, text="a token is required: open the URL the "
                                "command printed at start\n")
        html = resources.files("hexotica.view").joinpath("static/index.html").read_text("utf-8")
        return web.Response(text=html, content_type="text/html", headers=_HEADERS)

    async def _static(self, request: web.Request) -> web.Response:
        name = request.match_info["name"]
        kind = _STATIC.get(name)
        if kind is None:
            raise web.HTTPNotFound()
        text = resources.files("hexotica.view").joinpath(f"static/{name}").read_text("utf-8")
        return web.Response(text=text, content_type=kind, headers=_HEADERS)

    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        origin = request.headers.get("Origin")
        if origin != f"{request.scheme}://{request.host}":
            return web.Response(status=403, text="websocket refused: Origin is not this page's\n")
        if not self._token_ok(request):
            return web.Response(status=403, text="websocket refused: token missing or wrong\n")
        ws = web.WebSocketResponse(heartbeat=None, max_msg_size=1 << 16, timeout=CLOSE_TIMEOUT)
        await ws.prepare(request)
        page = _Page(ws, request)
        page.send(json.dumps(self.framer.hello(self.feed.mode, rate=self.rate,
                                               **self.feed.hello())))
        page.send(json.dumps(self.history.message()))
        self.pages.add(page)
        if self.latest is not None:
            page.frame = self._latest_text or self._encode_latest()
            page.wake.set()
        writer = asyncio.create_task(page.write(), name="view page writer")
        loop = asyncio.get_running_loop()
        read = 0
        try:
            async for msg in ws:
                if not page.may_send(loop.time()):
                    log.debug("view: a page sent too many messages; closed")
                    await page.close(WSCloseCode.POLICY_VIOLATION, b"too many messages")
                    break
                if msg.type is WSMsgType.TEXT:
                    await self._on_message(page, msg.data)
                read += 1
                if read % MESSAGES_PER_TURN == 0:
                    # queued messages are handed over without suspending: let the robot's
                    # timers run between batches
                    await asyncio.sleep(0)
        finally:
            self.pages.discard(page)
            writer.cancel()
            await asyncio.wait([writer])
            if not writer.cancelled() and isinstance(writer.exception(), Exception):
                # the page went away under a send: its end, not ours
                log.debug("view page writer ended: %r", writer.exception())
        return ws

    async def _on_message(self, page: _Page, data: str) -> None:
        try:
            msg = json.loads(data)
            if not isinstance(msg, dict):
                raise ValueError("a message is a JSON object")
            async with self._lock:
                reply = await self.feed.command(msg)
        except Exception as exc:  # the robot refused, or a bad message: the page is told
            page.send(json.dumps({"type": "error", "message": str(exc) or type(exc).__name__}))
            return
        if reply.get("type") == "status":
            self._broadcast(json.dumps(reply))
        else:
            page.send(json.dumps(reply))

