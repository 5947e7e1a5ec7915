"""``hexotica bench master``: the bus master's transaction rate against the wire-time limit.

Theory of operation
-------------------
Three simulated slaves (real :class:`~hexotica.node.slave.SlaveNode` s, their 100 Hz and
1 kHz leg tasks running) and a master share one :class:`~hexotica.devices.SimBus` at 115200
baud, in this process. The master asks the six legs for their status, round robin, as fast as
the line allows: REQ_STATUS (11 bytes) then SND_STATUS (19 bytes) a turnaround (1 ms) later, so
the limit is ``1 / (30 bytes * 10 bits / baud + turnaround)`` = 277.5 transactions/s.

Two masters, in the same run and on the same loops:

- ``busmaster``: :class:`~hexotica.node.bus_master.BusMaster` (lock, per-slave seq, absolute
  deadline, reader task, statistics);
- ``bare``: the least a master can do: write the frame, feed the drop's bytes to a decoder,
  stop at the first reply (no deadline, no retry, no task): the peer that shows what BusMaster's
  machinery costs.

Each runs on the virtual-time loop (the bus model alone: it must reach the limit exactly), the
precise loop and asyncio's default loop (real time). The headline is each row's rate as a
fraction of the limit, and busmaster / bare on the same loop.

A last row times, on virtual time, how long a silent slave takes to be declared unreachable,
against the formula of docs/master.md.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import sys
import time
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any

import numpy as np

from hexotica.cli.options import check_output, real, write_output
from hexotica.control import description
from hexotica.devices import Drop, SimBus
from hexotica.node.bus_master import BusMaster, SlaveUnreachable
from hexotica.node.slave import simulated_slave
from hexotica.proto import Decoder, Frame, ReqStatus, encode
from hexotica.proto.wire import MAX_REPLY_BYTES, LineTiming
from hexotica.runtime import precise_loop_factory, virtual_loop_factory
from hexotica.runtime.stats import percentile

#: longest line time per row (the run is about four rows of it)
MAX_SECONDS = 600.0

BAUD = 115200
ADDRESSES = (1, 2, 3)
#: the line's timing: REQ_STATUS (11 bytes) + a turnaround + SND_STATUS (19) per transaction
TIMING = LineTiming(BAUD)
LIMIT = 1.0 / TIMING.exchange(len(encode(Frame(addr=1, seq=0, message=ReqStatus(0)))),
                              MAX_REPLY_BYTES)


async def _bare(drop: Drop, n: int, rtts: list[float]) -> None:
    loop = asyncio.get_running_loop()
    decoder = Decoder()
    for i in range(n):
        addr, leg = ADDRESSES[i % 3], (i // 3) % 2
        t0 = loop.time()
        await drop.write(encode(Frame(addr=addr, seq=i % 256, message=ReqStatus(leg))))
        while not any(f.reply for f in decoder.feed(await drop.read())):
            pass
        rtts.append(loop.time() - t0)


async def _busmaster(drop: Drop, n: int, rtts: list[float]) -> dict[str, int]:
    loop = asyncio.get_running_loop()
    async with BusMaster(drop, baud=BAUD, seq_start=0) as m:
        for i in range(n):
            t0 = loop.time()
            # counted in the stats: a stalled loop can starve a slave for 100 ms on a real clock
            with contextlib.suppress(SlaveUnreachable):
                await m.request(ADDRESSES[i % 3], ReqStatus((i // 3) % 2))
            rtts.append(loop.time() - t0)
        return {"retries": m.stats.retries, "timeouts": m.stats.timeouts,
                "unreachable": m.stats.unreachable}


async def _measure(which: str, seconds: float, virtual: bool) -> dict[str, Any]:
    loop = asyncio.get_running_loop()
    desc = description.load()
    bus = SimBus(BAUD, spin=0.0 if virtual else 300e-6)
    nodes = [simulated_slave(bus.attach(f"slave{a}"), desc, a, seed=a)[0] for a in ADDRESSES]
    tasks = [asyncio.create_task(n.serve()) for n in nodes]
    drop = bus.attach("master")
    n = max(30, int(seconds * LIMIT))
    rtts: list[float] = []
    extra: dict[str, int] = {}
    try:
        await asyncio.sleep(0.05)  # let the leg tasks settle into their rates
        t0, w0 = loop.time(), time.perf_counter()
        if which == "bare":
            await _bare(drop, n, rtts)
        else:
            extra = await _busmaster(drop, n, rtts)
        took, wall = loop.time() - t0, time.perf_counter() - w0
    finally:
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        bus.close()
    rate = n / took
    a = np.array(rtts)
    return {
        "transactions": n,
        "rate_per_s": rate,
        "of_limit": rate / LIMIT,
        "rtt_p50_us": percentile(a, 50) * 1e6,
        "rtt_p99_us": percentile(a, 99) * 1e6,
        "wall_s": wall,
        **extra,
    }


async def _unreachable() -> dict[str, Any]:
    loop = asyncio.get_running_loop()
    bus = SimBus(BAUD)
    bus.attach("nobody")
    # give_up=0: the row times one request's four attempts (the silence window's timing is
    # tested in tests/node/test_give_up.py and shown by ``hexotica bench faults``)
    m = BusMaster(bus.attach("master"), baud=BAUD, seq_start=0, give_up=0)
    out: dict[str, Any] = {}
    async with m:
        for key in ("first", "marked"):
            t0 = loop.time()
            try:
                await m.request(1, ReqStatus(0))
            except SlaveUnreachable:
                out[f"{key}_ms"] = (loop.time() - t0) * 1e3
    window = m.reply_window(11)
    out["formula_first_ms"] = (4 * window + 3 * m.quiet_gap) * 1e3
    # a request after one given up first waits the quiet gap (a late reply may be on the line)
    out["formula_marked_ms"] = (m.quiet_gap + window) * 1e3
    bus.close()
    return out


def _run_on(factory: Callable[[], asyncio.AbstractEventLoop],
            main: Coroutine[Any, Any, Any]) -> Any:
    with asyncio.Runner(loop_factory=factory) as runner:
        return runner.run(main)


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=real(0.0, MAX_SECONDS, lo_open=True), default=1.5,
                        metavar="S", help=f"line time per real-clock row, at most {MAX_SECONDS:g} "
                        "(default 1.5)")
    parser.add_argument("--json", type=Path, default=Path("bench-master.json"), metavar="FILE",
                        help="where to write the results (default ./bench-master.json)")


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    check_output(args.json, "--json")
    console = Console(width=None if sys.stdout.isatty() else 120)
    loops: list[tuple[str, Callable[[], asyncio.AbstractEventLoop], bool]] = [
        ("virtual", virtual_loop_factory, True),
        ("precise", precise_loop_factory, False),
        ("default", asyncio.new_event_loop, False),
    ]
    rows: list[dict[str, Any]] = []
    with console.status("measuring") as status:
        for loop_name, factory, virtual in loops:
            for which in ("bare", "busmaster"):
                status.update(f"{which} on the {loop_name} loop")
                r = _run_on(factory, _measure(which, args.seconds, virtual))
                rows.append({"master": which, "loop": loop_name, **r})
        unreachable = _run_on(virtual_loop_factory, _unreachable())
    by = {(r["master"], r["loop"]): r for r in rows}
    for r in rows:
        r["vs_bare"] = r["rate_per_s"] / by[("bare", r["loop"])]["rate_per_s"]

    table = Table(title=f"REQ_STATUS + SND_STATUS over SimBus at {BAUD} baud, 3 slaves running, "
                  f"limit {LIMIT:.1f}/s")
    for col in ("master", "loop", "n", "rate /s", "of limit", "vs bare", "rtt p50 us",
                "rtt p99 us", "timeouts", "retries", "unreach."):
        table.add_column(col, justify="left" if col in ("master", "loop") else "right")
    for r in rows:
        table.add_row(r["master"], r["loop"], str(r["transactions"]), f"{r['rate_per_s']:.1f}",
                      f"{r['of_limit']:.3f}", f"{r['vs_bare']:.3f}", f"{r['rtt_p50_us']:.0f}",
                      f"{r['rtt_p99_us']:.0f}", str(r.get("timeouts", "-")),
                      str(r.get("retries", "-")), str(r.get("unreachable", "-")))
    console.print(table)
    u = unreachable
    console.print(f"silent slave, virtual time: unreachable after {u['first_ms']:.2f} ms "
                  f"(formula {u['formula_first_ms']:.2f}), then {u['marked_ms']:.2f} ms per "
                  f"request while marked (formula {u['formula_marked_ms']:.2f})")
    write_output(args.json, json.dumps({"baud": BAUD, "limit_per_s": LIMIT, "rows": rows,
                                        "unreachable": unreachable}, indent=2) + "\n")
    console.print(f"wrote {args.json}")
    return 0
