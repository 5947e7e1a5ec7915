"""``hexotica slave``: one leg slave on simulated joints, serving the bus until QUIT.

It opens ``--port`` (a device path such as ``/dev/ttyUSB0`` or ``/dev/pts/5``, or a pyserial
URL such as ``socket://127.0.0.1:7000`` for ``hexotica bus``), builds the legs that the robot
description gives ``--address`` (or ``--legs K`` of them) on simulated joints, and answers
PROTOCOL.md requests. QUIT (addressed or broadcast) makes it acknowledge, stop its legs and
exit 0; Ctrl-C stops it the same way (exit 130). On a terminal a status line shows what it
has served and what each leg is doing.

If its node dies the command fails (one line, exit 1): the stream broke, or the legs' control
loop died while serving. In the second case the node has gone on answering until QUIT, so the
master learnt of it (every leg FATAL, ERR_CTL_LOOP_FAILED); the exit status says it too.

It runs on the precise loop by default: the stock epoll loop rounds every timer up to whole
milliseconds, which makes a 1 kHz ``leg_handler_pid`` skip about one tick in eight
(``hexotica bench jitter`` shows it); ``--loop default`` is there for comparison.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from hexotica.cli import UsageError
from hexotica.cli.options import BAUD, add_loop_option, run_on_loop
from hexotica.errors import HexoticaError

if TYPE_CHECKING:
    from hexotica.control.description import RobotDescription
    from hexotica.node.slave import SlaveNode



class SlaveDied(HexoticaError):
    """The slave node stopped on an error before QUIT (exit 1)."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--port",
        required=True,
        metavar="URL",
        help="serial port path (/dev/ttyUSB0, /dev/pts/5) or pyserial URL (socket://HOST:PORT)",
    )
    parser.add_argument("--address", required=True, type=int, metavar="N", help="1..255")
    parser.add_argument(
        "--legs", type=int, metavar="K", help="legs to drive, 1..6 (default: the topology's)"
    )
    parser.add_argument(
        "--robot", type=Path, metavar="FILE", help="robot description (default: packaged)"
    )
    parser.add_argument("--baud", type=int, metavar="B", help="default: the description's")
    parser.add_argument("--rs485", action="store_true", help="kernel RS-485 mode if supported")
    parser.add_argument(
        "--echo", action="store_true", help="strip the local echo of a two-wire adapter"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulated pots' noise")
    add_loop_option(parser)


def run(args: argparse.Namespace) -> int:
    if not 1 <= args.address <= 255:
        raise UsageError(f"--address must be 1..255, got {args.address}")
    if args.legs is not None and not 1 <= args.legs <= 6:
        raise UsageError(f"--legs must be 1..6, got {args.legs}")
    if args.baud is not None and not BAUD.holds(args.baud):
        raise UsageError(f"--baud must be {BAUD}, got {args.baud}")
    from hexotica.control import description

    desc = description.load(args.robot)
    if args.legs is None and desc.slave(args.address) is None:
        addresses = ", ".join(str(s.address) for s in desc.slaves)
        raise UsageError(
            f"--address {args.address} is not in {desc.source}'s topology (addresses "
            f"{addresses}); pass --legs K to drive K legs anyway"
        )
    return run_on_loop(args.loop, _serve(args, desc))


async def _serve(args: argparse.Namespace, desc: RobotDescription) -> int:
    from hexotica.devices import open_serial
    from hexotica.node.slave import SlaveFailed, describe, simulated_slave

    baud = args.baud or desc.baud
    stream = open_serial(args.port, baud, rs485=args.rs485, echo=args.echo)
    try:
        node, _ = simulated_slave(
            stream, desc, args.address, args.legs, seed=args.seed, baud=baud
        )
        names = ", ".join(f"{leg.module.value} {leg.side.value}" for leg in node.legs)
        print(
            f"hexotica slave {args.address}: {len(node.legs)} legs ({names}) on {args.port} "
            f"at {baud} baud; serving until QUIT",
            file=sys.stderr,
            flush=True,
        )
        try:
            if sys.stderr.isatty():
                await _serve_with_status(node)
            else:
                await node.serve()
        except SlaveFailed:
            raise
        except Exception as exc:  # the node died (its TaskGroup's error): one line, exit 1
            raise SlaveDied(f"slave {args.address}: stopped: {describe(exc)}") from exc
        st = node.stats
        print(
            f"hexotica slave {args.address}: QUIT after {st.requests} requests "
            f"({st.retries} retries, {st.naks} NAKs, {st.broadcasts} broadcasts); legs stopped",
            file=sys.stderr,
        )
    finally:
        await stream.close()
    return 0


async def _serve_with_status(node: SlaveNode) -> None:
    """Serve, with a live status line on the terminal (refreshed by us: no thread)."""
    from rich.console import Console
    from rich.live import Live
    from rich.text import Text

    with Live(console=Console(stderr=True), transient=True, auto_refresh=False) as live:
        serving = asyncio.create_task(node.serve())
        try:
            while not serving.done():
                live.update(Text(node.status_line(), no_wrap=True), refresh=True)
                await asyncio.wait([serving], timeout=0.5)
        finally:
            serving.cancel()
            await asyncio.gather(serving, return_exceptions=True)
        serving.result()
