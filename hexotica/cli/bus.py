"""``hexotica bus``: one RS-485 line for separate processes, as a TCP hub.

Theory of operation
-------------------
Each TCP connection is one drop. Whatever a drop sends reaches every other drop (and itself
with ``--echo``), so a master and slaves in separate processes share a line by opening
``socket://HOST:PORT`` (pyserial's URL, hence :func:`hexotica.devices.open_serial`).

- Unpaced (the default): bytes are relayed as they come, in arrival order.
- ``--baud B`` (or any ``--faults``): the line is a :class:`~hexotica.devices.SimBus` on the
  hub's real clock, so bytes take their wire time, simultaneous senders collide, and the
  seeded faults apply. Without ``--baud``, faults pace at 115200.

The hub listens on loopback unless told otherwise, prints where, and prints the drop count
whenever it changes. SIGINT (Ctrl-C) or SIGTERM drops every connection (aborted: nothing
buffered for a drop is waited for) and exits 0. Floods, slow and stalled drops: see
:mod:`hexotica.node.hub`.
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from collections.abc import Callable

from hexotica.cli import UsageError
from hexotica.cli.options import BAUD
from hexotica.devices import BusFaults
from hexotica.node.hub import Hub, is_loopback
from hexotica.runtime import run_precise

#: where the hub listens by default (loopback; 4850 is unassigned)
DEFAULT_LISTEN = "127.0.0.1:4850"


def parse_listen(text: str) -> tuple[str, int]:
    """``"HOST:PORT"`` or ``"[V6]:PORT"`` -> (host, port); :class:`UsageError` if malformed."""
    host, sep, port_text = text.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not sep or not host or not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise UsageError(f"--listen {text!r}: expected HOST:PORT with PORT 0..65535, "
                         f"e.g. {DEFAULT_LISTEN}")
    return host, int(port_text)


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--listen", default=DEFAULT_LISTEN, metavar="HOST:PORT",
                        help=f"address to listen on (default {DEFAULT_LISTEN}; port 0 picks one)")
    parser.add_argument("--baud", type=int, default=None, metavar="B",
                        help="pace bytes at this baud rate, 8N1, with collisions "
                             "(default: relay unpaced)")
    parser.add_argument("--faults", default=None, metavar="SPEC",
                        help="inject line faults, e.g. ber=1e-5,drop=1e-4,garbage=2,"
                             "latency=0.002,jitter=0.001,silence=0.1,silence_time=1")
    parser.add_argument("--echo", action="store_true",
                        help="every drop also hears its own bytes (a two-wire transceiver)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the fault generator")


async def serve(hub: Hub, host: str, port: int, out: Callable[[str], None]) -> None:
    """Run ``hub`` until SIGINT or SIGTERM."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        bound_host, bound_port = await hub.start(host, port)
        line = "unpaced" if hub.baud is None else f"{hub.baud} baud"
        if hub.bus is not None:
            line += f", faults {hub.bus.faults}"
        shown = f"[{bound_host}]" if ":" in bound_host else bound_host  # IPv6 in brackets
        where = f"{shown}:{bound_port}"
        out(f"hexotica bus: listening on {where} ({line}); join with --port socket://{where}")
        if not is_loopback(bound_host):
            out("hexotica bus: warning: listening beyond loopback: anyone who can reach this "
                "address can drive the line")
        await stop.wait()
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
        await hub.close()
    out(f"hexotica bus: stopped ({hub.bytes_in} bytes received from drops)")


def run(args: argparse.Namespace) -> int:
    host, port = parse_listen(args.listen)
    if args.baud is not None and not BAUD.holds(args.baud):
        raise UsageError(f"--baud must be {BAUD}, got {args.baud}")
    try:
        faults = BusFaults.parse(args.faults) if args.faults is not None else None
    except ValueError as exc:
        raise UsageError(f"--faults: {exc}") from None

    def out(text: str) -> None:
        print(text, flush=True)

    def changed(count: int, what: str) -> None:
        out(f"hexotica bus: {count} drop{'s' if count != 1 else ''} ({what})")

    hub = Hub(baud=args.baud, faults=faults, echo=args.echo, seed=args.seed, on_change=changed)
    # Paced, the line's timers want microsecond timeouts (epoll rounds up to milliseconds).
    runner = run_precise if hub.bus is not None else asyncio.run
    try:
        runner(serve(hub, host, port, out))
    except KeyboardInterrupt:  # a second Ctrl-C during shutdown
        print("hexotica bus: interrupted", file=sys.stderr)
    return 0
