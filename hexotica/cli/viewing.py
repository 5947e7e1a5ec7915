"""``--view [HOST:]PORT``: the live web view, for the commands that run a robot.

Three calls for a command (``walk --realtime``, ``master``, ``drive``, ``replay``)::

    add_view_option(parser)            # in configure()
    check_view(args)                   # with the other checks: exit 2 for a bad address
    async with viewing(robot, args.view):   # around the run, once the robot is up
        ...

``--view`` alone serves http://127.0.0.1:8765/; ``--view 9000``, ``--view 0.0.0.0:9000``
(any address of this machine: a token is then required, and printed in the URL),
``--view [::1]:9000``. Port 0 takes a free port. :func:`viewing` prints the URL to open on
stderr once the server listens; an address it cannot bind ends the run with one line (exit 1).
"""

from __future__ import annotations

import argparse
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
