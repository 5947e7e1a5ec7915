"""``hexotica bench bus``: how close transactions get to the wire-time limit, and hub latency.

Theory of operation
-------------------
Part 1, **transaction rate over SimBus at 115200 baud.** A master drop sends a MOVE_LEG request
(4-byte payload, 13 bytes framed per PROTOCOL.md) and waits for the slave's ACK (10 bytes); the
slave replies a turnaround (max(1 ms, 3.5 character times)) after the request's last byte, and
the master sends the next request as soon as the ACK's last byte is in. The limit is therefore
``1 / (23 bytes * 10 bits / baud + turnaround)``. The same code runs in four rows of one run:

- ``virtual``: the virtual-time loop, the bus model alone (any dead time it added would show);
- ``precise``: the project's precise loop, real time, both nodes writing at their deadlines
  (``Drop.write_at``: the slave at its turnaround's end, the master at the ACK's last stop bit),
  so that a late wake-up (a loaded machine runs this process milliseconds late) does not push
  the line's timeline; what the nodes' code takes after their bytes came still counts in full,
  and the bus still delivers no byte before its line time (0.3 ms spin before each delivery);
- ``precise_as_handed``: the same loop with the writes made when the code gets to them (the
  slave sleeps out its turnaround with a hybrid wait): every late wake-up pushes the line;
- ``default``: asyncio's default loop with plain timers, writes as handed (the peer: what plain
  asyncio gets).

The slave counts its turnaround from the request's last stop bit (``Drop.rx_time``), as a UART
interrupt would timestamp it, not from when its task got to run. Each row also reports how late
the writes were handed over after their deadlines on the real clock (``late``), and how late
they started on the line (``pushed``): the waiting, and what of it the line paid.

Part 2, **round trip between two processes over the hub.** ``hexotica bus`` runs as a child
process; a responder process joins it with ``open_serial("socket://...")`` and ACKs every
request; this process is the master, also through ``open_serial``. Peers in the same run: the
same responder connected straight to the master over TCP (no hub), and the hub paced at 115200
baud (whose floor is the 23 bytes' wire time).

Frames come from ``hexotica.proto.encode`` and every byte received goes through a
``hexotica.proto.Decoder``, as in a node.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import re
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any

from hexotica.cli.options import check_output, integer, write_output
from hexotica.devices import ByteStream, LinkClosed, SimBus, open_serial
from hexotica.errors import HexoticaError
from hexotica.proto import Ack, Decoder, Frame, Instruction, MoveLeg, encode
from hexotica.proto.wire import LineTiming

#: most transactions or round trips one part runs (1000 take about 3 s per real loop)
MAX_COUNT = 1_000_000

BAUD = 115200
#: the line's timing (wire times, turnaround): the one formula the bus master and SimBus use
TIMING = LineTiming(BAUD)
#: how early the precise run's bus wakes before a delivery to spin until it is due
SPIN = 300e-6
#: an overall bound on every wait of the benchmark
TIMEOUT = 10.0


class BenchError(HexoticaError):
    """The benchmark could not run (a child process failed, a reply never came)."""


def request(seq: int) -> bytes:
    """MOVE_LEG(leg 0, via 1, speed 100) to slave 1: 13 bytes on the wire."""
    return encode(Frame(addr=1, seq=seq, message=MoveLeg(leg=0, via=1, speed=100)))


def ack(seq: int) -> bytes:
    """Slave 1's ACK of MOVE_LEG: 10 bytes on the wire."""
    return encode(Frame(addr=1, seq=seq, message=Ack(Instruction.MOVE_LEG), reply=True))


Pending = list[Frame]


async def next_frame(stream: ByteStream, decoder: Decoder, queue: Pending) -> Frame:
    while not queue:
        queue.extend(decoder.feed(await stream.read()))
    return queue.pop(0)


# -- part 1: transaction rate over SimBus -------------------------------------------------

#: the rows of part 1: (name, loop, writes timed with Drop.write_at, bus delivery spin)
RATE_RUNS: tuple[tuple[str, str, bool, float], ...] = (
    ("virtual", "virtual", True, 0.0),
    ("precise", "precise", True, SPIN),
    ("precise_as_handed", "precise", False, SPIN),
    ("default", "default", False, 0.0),
)


async def _transactions(n: int, timed: bool, spin: float) -> dict[str, float]:
    """``n`` transactions; ``timed``: both nodes write at their deadlines (``Drop.write_at``),
    else as handed (the slave sleeps out its turnaround: a hybrid wait when ``spin``)."""
    loop = asyncio.get_running_loop()
    real = not getattr(loop, "is_virtual", False)
    bus = SimBus(BAUD, spin=spin if real else 0.0)
    master, slave = bus.attach("master"), bus.attach("slave1")
    gap = TIMING.turnaround
    wait: Callable[[float], Coroutine[Any, Any, None]]
    if spin > 0 and real:
        from hexotica.runtime import HybridWait

        wait = HybridWait().sleep_until
    else:
        async def wait(deadline: float) -> None:
            await asyncio.sleep(max(0.0, deadline - loop.time()))
    #: per write of either node, seconds after its deadline: when the code handed it over
    #: (real clock), and when it started on the line (what the line's timeline paid)
    handed: list[float] = []
    pushed: list[float] = []

    def account(deadline: float, line_start: float) -> None:
        handed.append(max(0.0, loop.time() - deadline))
        pushed.append(max(0.0, line_start - deadline))

    async def slave_node() -> None:
        frames, queue = Decoder(), Pending()
        with contextlib.suppress(LinkClosed):
            while True:
                got = await next_frame(slave, frames, queue)
                if not got.reply:
                    # turnaround from the request's last stop bit, as a UART interrupt sees it
                    deadline = slave.rx_time + gap
                    if timed:
                        account(deadline, slave.line_now())
                        await slave.write_at(ack(got.seq), deadline)
                    else:
                        await wait(deadline)
                        account(deadline, loop.time())
                        await slave.write(ack(got.seq))

    server = asyncio.create_task(slave_node())
    frames, queue = Decoder(), Pending()
    start = loop.time()
    done = 0
    durations = []
    for i in range(n):
        seq = i & 0xFF
        t0 = loop.time()
        async with asyncio.timeout(TIMEOUT):  # not wait_for: that adds a task per frame
            if timed and i:
                # as soon as the ACK's last byte is in (plus what this code took since)
                account(master.rx_time, master.line_now())
                await master.write_at(request(seq), master.rx_time)
            else:
                if i:
                    account(master.rx_time, loop.time())
                await master.write(request(seq))
            while True:
                got = await next_frame(master, frames, queue)
                if got.reply and got.seq == seq:
                    done += 1
                    break
        durations.append(loop.time() - t0)
    elapsed = loop.time() - start
    bus.close()
    server.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await server
    wire = TIMING.wire_time(len(request(0)) + len(ack(0)))
    limit = 1.0 / TIMING.exchange(len(request(0)), len(ack(0)))
    rate = done / elapsed
    durations.sort()
    median = statistics.median(durations)
    return {"transactions": done, "elapsed_s": elapsed, "rate_per_s": rate,
            "limit_per_s": limit, "of_limit": rate / limit,
            "median_transaction_us": median * 1e6,
            "p99_transaction_us": durations[int(0.99 * (len(durations) - 1))] * 1e6,
            "of_limit_at_median": 1.0 / limit / median, "wire_s": wire,
            "turnaround_s": gap, "utilisation": bus.stats.utilisation,
            "collisions": bus.stats.collisions, "timed_writes": timed, "spin_s": spin,
            "handed_late_mean_us": statistics.fmean(handed) * 1e6 if handed else 0.0,
            "handed_late_max_us": max(handed, default=0.0) * 1e6,
            "line_pushed_mean_us": statistics.fmean(pushed) * 1e6 if pushed else 0.0,
            "line_pushed_max_us": max(pushed, default=0.0) * 1e6}


def transaction_rate(kind: str, n: int) -> dict[str, float]:
    """Part 1 on one of :data:`RATE_RUNS` (``virtual``, ``precise``, ``precise_as_handed``,
    ``default``)."""
    from hexotica.runtime import precise_loop_factory, virtual_loop_factory

    _, loop_kind, timed, spin = next(r for r in RATE_RUNS if r[0] == kind)
    factory: Callable[[], asyncio.AbstractEventLoop] | None = {
        "virtual": virtual_loop_factory, "precise": precise_loop_factory, "default": None,
    }[loop_kind]
    with asyncio.Runner(loop_factory=factory) as runner:
        return runner.run(_transactions(n, timed, spin))


# -- part 2: round trips between processes ------------------------------------------------

def responder_main(url: str) -> None:
    """The child process that ACKs every request it hears on ``url``."""

    async def main() -> None:
        stream = open_serial(url, BAUD)
        frames, queue = Decoder(), Pending()
        with contextlib.suppress(LinkClosed, HexoticaError):
            while True:
                got = await next_frame(stream, frames, queue)
                if not got.reply:
                    await stream.write(ack(got.seq))

    asyncio.run(main())


def _child(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, *args], stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


def _stop(proc: subprocess.Popen[str]) -> str:
    """Terminate a child (if still running), reap it, close its pipes; returns its stderr."""
    if proc.poll() is None:
        proc.terminate()
    try:
        _, err = proc.communicate(timeout=5.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return err or ""


def _responder(url: str) -> subprocess.Popen[str]:
    return _child("-c", f"from hexotica.bench.bus import responder_main; responder_main({url!r})")


async def _round_trips(n: int, read: Callable[[], Coroutine[Any, Any, bytes]],
                       write: Callable[[bytes], Coroutine[Any, Any, None]]) -> list[float]:
    frames, queue = Decoder(), Pending()

    class _Reader:
        async def read(self) -> bytes:
            return await read()

    reader: Any = _Reader()
    # the responder may still be connecting: retry the first request until it answers
    for attempt in range(200):
        await write(request(attempt & 0xFF))
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(next_frame(reader, frames, queue), 0.05)
            break
    else:
        raise BenchError("the responder never answered")
    await asyncio.sleep(0.1)
    queue.clear()
    times = []
    for i in range(n):
        seq = i & 0xFF
        t0 = time.perf_counter()
        async with asyncio.timeout(TIMEOUT):
            await write(request(seq))
            while True:
                got = await next_frame(reader, frames, queue)
                if got.reply and got.seq == seq:
                    break
        times.append(time.perf_counter() - t0)
    return times


async def _via_hub(n: int, baud: int | None) -> list[float]:
    hub = _child("-m", "hexotica", "bus", "--listen", "127.0.0.1:0",
                 *(["--baud", str(baud)] if baud else []))
    responder = None
    try:
        assert hub.stdout is not None
        line = await asyncio.wait_for(asyncio.to_thread(hub.stdout.readline), TIMEOUT)
        match = re.search(r"listening on (\S+):(\d+)", line)
        if not match:
            detail = (line + _stop(hub)).strip().splitlines()
            raise BenchError(f"hexotica bus did not start: {detail[-1] if detail else 'no output'}")
        url = f"socket://{match[1]}:{match[2]}"
        responder = _responder(url)
        master = open_serial(url, BAUD)
        try:
            return await _round_trips(n, master.read, master.write)
        finally:
            await master.close()
    finally:
        if responder is not None:
            _stop(responder)
        _stop(hub)


async def _direct(n: int) -> list[float]:
    conns: asyncio.Queue[tuple[asyncio.StreamReader, asyncio.StreamWriter]] = asyncio.Queue()

    async def accept(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        await conns.put((r, w))

    server = await asyncio.start_server(accept, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    responder = _responder(f"socket://127.0.0.1:{port}")
    try:
        reader, writer = await asyncio.wait_for(conns.get(), TIMEOUT)

        async def read() -> bytes:
            data = await reader.read(4096)
            if not data:
                raise LinkClosed("responder closed")
            return data

        async def write(data: bytes) -> None:
            writer.write(data)
            await writer.drain()

        try:
            return await _round_trips(n, read, write)
        finally:
            writer.close()
    finally:
        _stop(responder)
        server.close()
        await server.wait_closed()


def _summary(times: list[float]) -> dict[str, float]:
    ordered = sorted(times)
    return {"n": len(ordered), "median_us": statistics.median(ordered) * 1e6,
            "p99_us": ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))] * 1e6,
            "max_us": ordered[-1] * 1e6}


# -- the command --------------------------------------------------------------------------

def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--transactions", type=integer(1, MAX_COUNT), default=1000, metavar="N",
                        help="transactions per loop in part 1 (default 1000, ~3 s per real loop)")
    parser.add_argument("--round-trips", type=integer(1, MAX_COUNT), default=1000, metavar="N",
                        help="round trips per path in part 2 (default 1000)")
    parser.add_argument("--json", type=Path, default=Path("bench-bus.json"), metavar="FILE",
                        help="where to write the results (default ./bench-bus.json)")


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    from hexotica.cli import UsageError

    if args.transactions < 1 or args.round_trips < 10:
        raise UsageError("--transactions must be >= 1 and --round-trips >= 10")
    check_output(args.json, "--json")
    console = Console(width=None if sys.stdout.isatty() else 120)
    results: dict[str, Any] = {"baud": BAUD, "request_bytes": len(request(0)),
                               "ack_bytes": len(ack(0)), "turnaround_s": TIMING.turnaround}
    steps: list[tuple[str, Callable[[], Any]]] = [
        *((f"rate {kind}", lambda kind=kind: transaction_rate(kind, args.transactions))
          for kind, *_ in RATE_RUNS),
        ("rtt hub", lambda: _summary(asyncio.run(_via_hub(args.round_trips, None)))),
        ("rtt direct", lambda: _summary(asyncio.run(_direct(args.round_trips)))),
        ("rtt hub@115200", lambda: _summary(asyncio.run(_via_hub(args.round_trips // 2, BAUD)))),
    ]
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("bus benchmark", total=len(steps))
        for name, step in steps:
            progress.update(task, description=name)
            results[name.replace(" ", "_").replace("@", "_")] = step()
            progress.advance(task)

    limit = results["rate_virtual"]["limit_per_s"]
    rate = Table(title=f"Transactions over SimBus at {BAUD} baud: 4-byte MOVE_LEG + ACK, "
                       f"turnaround {TIMING.turnaround * 1e3:.1f} ms, limit {limit:.1f}/s")
    for col in ("loop", "writes", "tx/s", "of limit", "median tx", "p99 tx", "at median",
                "line busy", "late", "pushed"):
        rate.add_column(col, justify="right", no_wrap=True)
    for kind, loop_kind, timed, _ in RATE_RUNS:
        r = results[f"rate_{kind}"]
        rate.add_row(loop_kind + (" (peer)" if kind == "default" else ""),
                     "deadline" if timed else "handed",
                     f"{r['rate_per_s']:.1f}",
                     f"{100 * r['of_limit']:.1f}%", f"{r['median_transaction_us']:.0f} us",
                     f"{r['p99_transaction_us']:.0f} us", f"{100 * r['of_limit_at_median']:.1f}%",
                     f"{100 * r['utilisation']:.1f}%", f"{r['handed_late_mean_us']:.0f} us",
                     f"{r['line_pushed_mean_us']:.0f} us")
    console.print(rate)
    console.print("writes: 'deadline' = Drop.write_at its deadline (a late wake-up does not push "
                  "the line; the code's own time after its bytes came does), 'handed' = "
                  "Drop.write when the code gets to it. at median: of limit at the median tx. "
                  "late / pushed: mean per write of how long after its deadline (turnaround end; "
                  "the ACK's last stop bit) the code handed it over / it started on the line")

    rtt = Table(title="Round trip, request -> ACK, master and responder in separate processes")
    for col in ("path", "n", "median", "p99", "max", "median vs direct"):
        rtt.add_column(col, justify="right")
    direct = results["rtt_direct"]["median_us"]
    for key, label in (("rtt_direct", "direct TCP (peer)"), ("rtt_hub", "hexotica bus"),
                       ("rtt_hub_115200", f"hexotica bus --baud {BAUD}")):
        r = results[key]
        rtt.add_row(label, str(r["n"]), f"{r['median_us']:.0f} us", f"{r['p99_us']:.0f} us",
                    f"{r['max_us']:.0f} us", f"{r['median_us'] / direct:.2f}x")
    console.print(rtt)
    wire_us = results["rate_virtual"]["wire_s"] * 1e6
    console.print(f"wire time of request + ACK at {BAUD} baud: {wire_us:.0f} us "
                  f"(the paced hub's floor)")
    write_output(args.json, json.dumps(results, indent=2) + "\n")
    console.print(f"wrote {args.json}")
    return 0
