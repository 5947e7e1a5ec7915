"""``hexotica bench jitter``: how late a fixed-rate task wakes, strategy by strategy, in one run.

Theory of operation
-------------------
Every strategy runs the same empty step at ``--rate`` for ``--seconds`` on a fresh event loop,
one after the other, and records for each tick the wake time (``time.monotonic``, the clock of
every loop here except uvloop's cached millisecond clock) and the tick's deadline. From those:

- lateness = wake - deadline (percentiles, and the CDF in the plot);
- drift = the trend of lateness over the run (a Theil-Sen slope of per-bin median lateness vs
  deadline over all ticks, times the run's length): how far the run slipped from its own
  schedule, insensitive to a stall or a late tick anywhere (the naive loop's deadlines are the
  ideal grid ``start + i * period``, so its slip shows);
- missed = ticks skipped by the overrun policy; CPU = process time / wall time of the run.

cyclictest (rt-tests, C) runs the same period as a subprocess, as the reference for this
machine's wake-up latency; its histogram (1 us buckets) gives its percentiles. Progress is
drawn only between strategies: a refresh thread would disturb what is being measured.

A second, short section measures virtual time: simulated ticks per wall second of an empty
1 kHz task on :class:`~hexotica.runtime.VirtualEventLoop`, callback and coroutine steps, against
a hand-written ``asyncio.sleep`` loop on the same loop.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import importlib.util
import json
import os
import platform
import shutil
import time
from collections.abc import Callable, Coroutine, Iterator
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

from hexotica.app.cli import UsageError
from hexotica.app.options import check_output, integer, real, write_output
from hexotica.bench._cyclictest import run_cyclictest
from hexotica.bench._jitter_samples import BenchError, Recorder, Result
from hexotica.runtime import (
    FixedRateTask,
    HybridWait,
    precise_loop_factory,
    virtual_loop_factory,
)
from hexotica.runtime.task import WaitArg

HELP = (
    "timer lateness at a fixed rate: naive, absolute, hexotica default/precise, uvloop, cyclictest"
)

Plan = Callable[[float, float, int | None], Result | None]


# -- the strategies ------------------------------------------------------------------------------


async def _naive(rec: Recorder, n: int, period: float) -> None:
    start = time.monotonic()
    for i in range(n):
        rec.add(time.monotonic(), start + i * period)
        await asyncio.sleep(period)


async def _absolute(rec: Recorder, n: int, period: float) -> None:
    start = time.monotonic() + period
    for k in range(n):
        deadline = start + k * period
        await asyncio.sleep(deadline - time.monotonic())
        rec.add(time.monotonic(), deadline)


def _fixed_rate(wait: WaitArg) -> Callable[[Recorder, int, float], Any]:
    async def main(rec: Recorder, n: int, period: float) -> FixedRateTask:
        task: FixedRateTask

        def step() -> None:
            rec.add(time.monotonic(), task.deadline)
            if rec.n >= n:
                task.stop()

        task = FixedRateTask(step, 1 / period, name="jitter", wait=wait)
        await task.run()
        return task

    return main


@contextlib.contextmanager
def _scheduled(fifo: int | None) -> Iterator[None]:
    """Run the block under SCHED_FIFO at priority ``fifo`` (None: as is), then SCHED_OTHER."""
    if fifo is None:
        yield
        return
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo))
    except OSError as exc:
        raise BenchError(f"--fifo needs root or CAP_SYS_NICE: {exc.strerror}") from exc
    try:
        yield
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def _measure(
    name: str,
    factory: Callable[[], asyncio.AbstractEventLoop] | None,
    body: Callable[[Recorder, int, float], Coroutine[Any, Any, Any]],
    rate: float,
    seconds: float,
    fifo: int | None,
) -> Result:
    n = max(2, round(rate * seconds))
    rec = Recorder(n)
    with asyncio.Runner(loop_factory=factory) as runner:
        runner.run(asyncio.sleep(0))  # create the loop outside the measured interval
        with _scheduled(fifo):
            cpu0, wall0 = time.process_time(), time.monotonic()
            out = runner.run(body(rec, n, 1 / rate))
            cpu = (time.process_time() - cpu0) / (time.monotonic() - wall0)
    missed, note = None, ""
    if isinstance(out, FixedRateTask):
        missed = out.stats.missed
        if out.wait is not None:
            note = f"margin {out.wait.margin * 1e6:.0f}us spin {out.wait.spin_fraction:.0%}"
    elif name != "naive-sleep":
        missed = 0
    return rec.result(name, cpu, missed, note)


def _uvloop_factory() -> Callable[[], asyncio.AbstractEventLoop] | None:
    try:
        import uvloop
    except ImportError:
        return None
    factory: Callable[[], asyncio.AbstractEventLoop] = uvloop.new_event_loop
    return factory


def _strategies() -> list[tuple[str, Plan]]:
    def plan(
        name: str,
        factory: Callable[[], asyncio.AbstractEventLoop] | None,
        body: Callable[[Recorder, int, float], Coroutine[Any, Any, Any]],
    ) -> tuple[str, Plan]:
        return name, lambda rate, seconds, fifo: _measure(name, factory, body, rate, seconds, fifo)

    plans = [
        plan("naive-sleep", None, _naive),
        plan("absolute-default-loop", None, _absolute),
        plan("hexotica-default", None, _fixed_rate("auto")),
        plan("hexotica-precise", precise_loop_factory, _fixed_rate("auto")),
        # Not one of issue 3's names: the hybrid wait inside an ordinary (epoll) loop.
        plan("hexotica-hybrid-default-loop", None, _fixed_rate(HybridWait())),
    ]
    uv = _uvloop_factory()
    if uv is not None:
        plans.append(plan("uvloop", uv, _absolute))
    if shutil.which("cyclictest"):
        plans.append(("cyclictest", run_cyclictest))
    return plans


# -- virtual time throughput -------------------------------------------------------------------


def _virtual_throughput(sim_seconds: float) -> list[dict[str, Any]]:
    rate = 1000.0
    n = round(sim_seconds * rate)

    async def sleep_loop() -> int:
        loop = asyncio.get_running_loop()
        start = loop.time()
        for k in range(1, n + 1):
            await asyncio.sleep(start + k / rate - loop.time())
        return n

    def fixed(step: Callable[[], Any]) -> Callable[[], Coroutine[Any, Any, int]]:
        async def main() -> int:
            task = FixedRateTask(step, rate)
            running = task.start()
            await asyncio.sleep(sim_seconds - 0.5 / rate)
            task.stop()
            await running
            return task.ticks

        return main

    async def empty() -> None:
        pass

    rows = []
    cases: list[tuple[str, Callable[[], Coroutine[Any, Any, int]]]] = [
        ("asyncio.sleep loop (peer)", sleep_loop),
        ("FixedRateTask, coroutine step", fixed(empty)),
        ("FixedRateTask, callable step", fixed(lambda: None)),
    ]
    for name, main in cases:
        with asyncio.Runner(loop_factory=virtual_loop_factory) as runner:
            wall0 = time.perf_counter()
            ticks = runner.run(main())
            wall = time.perf_counter() - wall0
        rows.append(
            {
                "name": name,
                "ticks": ticks,
                "wall_s": round(wall, 4),
                "ticks_per_s": round(ticks / wall),
            }
        )
    return rows


# -- command line ------------------------------------------------------------------------------


#: the fastest rate an asyncio loop can time at all; beyond it every strategy only overruns
MAX_RATE = 20_000.0
#: ticks per strategy: the Recorder preallocates two doubles per tick (32 MB at the cap)
MAX_TICKS = 2_000_000
#: simulated seconds of the virtual-time section (1 kHz, three cases)
MAX_VIRTUAL_SECONDS = 1000.0


def configure(parser: argparse.ArgumentParser) -> None:
    add = parser.add_argument
    add(
        "--rate",
        type=real(0, MAX_RATE, lo_open=True),
        default=1000.0,
        metavar="HZ",
        help=f"tick rate, > 0 and <= {MAX_RATE:g} (default 1000)",
    )
    add(
        "--seconds",
        type=real(0, lo_open=True),
        default=3.0,
        metavar="S",
        help="run time of each strategy (default 3)",
    )
    add(
        "--json",
        type=Path,
        default=Path("bench-jitter.json"),
        metavar="FILE",
        help="where to write the results as JSON (default: ./bench-jitter.json)",
    )
    add("--plot", type=Path, metavar="FILE", help="write the lateness CDFs (PNG)")
    add(
        "--fifo",
        type=integer(1, 99),
        metavar="PRIO",
        help="measure under SCHED_FIFO at this priority (1-99), cyclictest too; needs root",
    )
    add(
        "--virtual-seconds",
        type=real(0, MAX_VIRTUAL_SECONDS),
        default=20.0,
        metavar="S",
        help="simulated seconds for the virtual-time section, 0 to "
        f"{MAX_VIRTUAL_SECONDS:g} (default 20; 0 skips it)",
    )


def run(args: argparse.Namespace) -> int:
    from hexotica.bench._jitter_report import print_report, write_plot

    ticks = args.rate * args.seconds
    if ticks > MAX_TICKS:
        raise UsageError(
            f"--rate {args.rate:g} --seconds {args.seconds:g} is {ticks:,.0f} ticks per strategy; "
            f"at most {MAX_TICKS:,} are recorded (lower --rate or --seconds)"
        )
    if round(ticks) < 2:
        raise UsageError(
            f"--rate {args.rate:g} --seconds {args.seconds:g} is {ticks:g} ticks per strategy; "
            "at least 2 are needed (raise --rate or --seconds)"
        )
    check_output(args.json, "--json")
    check_output(args.plot, "--plot")
    if args.plot and importlib.util.find_spec("matplotlib") is None:
        raise UsageError("--plot needs matplotlib, which is not installed: "
                         "pip install 'hexotica[plots]'")
    console = Console() if Console().is_terminal else Console(width=132)
    plans = _strategies()
    results: list[Result] = []
    columns = (TextColumn("[bold]jitter[/] {task.description}"), BarColumn(), MofNCompleteColumn())
    with Progress(*columns, console=console, auto_refresh=False, transient=True) as progress:
        job = progress.add_task("", total=len(plans) + (1 if args.virtual_seconds > 0 else 0))
        for name, plan in plans:
            progress.update(job, description=f"{name} ({args.seconds:g} s)")
            progress.refresh()
            result = plan(args.rate, args.seconds, args.fifo)
            if result is not None:
                results.append(result)
            progress.advance(job)
        virtual: list[dict[str, Any]] = []
        if args.virtual_seconds > 0:
            progress.update(job, description=f"virtual time ({args.virtual_seconds:g} sim s)")
            progress.refresh()
            virtual = _virtual_throughput(args.virtual_seconds)
            progress.advance(job)
        progress.refresh()
    doc: dict[str, Any] = {
        "rate_hz": args.rate,
        "seconds": args.seconds,
        "scheduler": "SCHED_OTHER" if args.fifo is None else f"SCHED_FIFO {args.fifo}",
        "strategies": [r.as_dict() for r in results],
        "virtual_time": virtual,
        "machine": {"python": platform.python_version(), "platform": platform.platform()},
    }
    doc["targets"] = print_report(console, doc)
    write_output(args.json, json.dumps(doc, indent=2) + "\n")
    console.print(f"wrote {args.json}")
    if args.plot:
        write_output(args.plot, lambda path: write_plot(path, results, args.rate, args.seconds))
        console.print(f"wrote {args.plot}")
    return 0
