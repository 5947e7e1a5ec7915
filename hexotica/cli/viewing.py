"""``--view [HOST:]PORT``: the live web view, for the commands that run a robot.

Three calls for a command (``walk --realtime``, ``master``, ``drive``, ``replay``)::

    add_view_option(parser)            # in configure()
    check_view(args)                   # with the other checks: exit 2 for a bad address
    async with viewing(robot, args.view):   # around the run, once the robot is up
        ...

``--view`` alone serves http://127.0.0.1:8765/; ``--view 9000``, ``--view 0.0.0.0:9000``
(any address of this machine: a token is then required, and printed in the URL),
``--view [::1]:9000``. Port 0 takes a free port. :func:`check_view` tries the address at once,
binding it as the server will (IPv6 only on an IPv6 socket, as asyncio does): an address that is
not this machine's (``[::ffff:127.0.0.1]`` among them: an IPv4-mapped address cannot be bound
on such a socket) or a port in use is exit 2 before the robot is set up. :func:`viewing` prints
the URL to open on stderr once the server listens; an address taken meanwhile ends the run with
one line (exit 1).
"""

from __future__ import annotations

import argparse
import contextlib
import ipaddress
import socket
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import TYPE_CHECKING, TextIO

from hexotica.cli import UsageError

if TYPE_CHECKING:
    from hexotica.view import LiveRobot, Replay, ViewServer

#: what ``--view`` alone means
DEFAULT_VIEW = "127.0.0.1:8765"


def add_view_option(parser: argparse.ArgumentParser, *, required: bool = False) -> None:
    """``--view [HOST:]PORT``; ``required``: the command always serves (default address)."""
    parser.add_argument(
        "--view", nargs="?", const=DEFAULT_VIEW, default=DEFAULT_VIEW if required else None,
        metavar="[HOST:]PORT",
        help=f"serve the live view in a browser at HOST:PORT (alone: {DEFAULT_VIEW}; loopback "
        "unless HOST says otherwise, which needs the token printed in the URL)")


def check_view(args: argparse.Namespace) -> None:
    """``args.view`` becomes (host, port) or stays None; UsageError names ``--view``."""
    if args.view is None:
        return
    from hexotica.view import parse_address

    try:
        args.view = parse_address(args.view)
    except ValueError as exc:
        raise UsageError(f"--view: {exc}") from None
    host, port = args.view
    try:
        _try_bind(host, port)
    except OSError as exc:
        shown = f"[{host}]" if ":" in host else host
        hint = ""
        with contextlib.suppress(ValueError):
            mapped = getattr(ipaddress.ip_address(host), "ipv4_mapped", None)
            if mapped is not None:
                hint = f" (an IPv4-mapped address: give the IPv4 one, {mapped}:{port})"
        raise UsageError(f"--view {shown}:{port}: cannot serve there: "
                         f"{exc.strerror or exc}{hint}") from None


def _try_bind(host: str, port: int) -> None:
    """Bind (and release) every address ``host`` names, as asyncio's ``create_server`` will;
    OSError if one cannot be."""
    infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    for family, kind, proto, _, address in infos:
        with socket.socket(family, kind, proto) as sock:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if family == socket.AF_INET6:
                with contextlib.suppress(OSError, AttributeError):
                    sock.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
            sock.bind(address)


@asynccontextmanager
async def viewing(source: LiveRobot | Replay, address: tuple[str, int] | None, *,
                  out: TextIO | None = None) -> AsyncIterator[ViewServer | None]:
    """Serve the view of ``source`` at ``address`` (from :func:`check_view`; None: no view)
    while the block runs; the URL is printed to ``out`` (stderr)."""
    if address is None:
        yield None
        return
    from hexotica.view import ViewServer

    host, port = address
    async with ViewServer(source, host, port) as server:
        print(f"hexotica: live view at {server.url}", file=out or sys.stderr, flush=True)
        yield server
