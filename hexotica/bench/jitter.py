"""``hexotica bench jitter``: how late a fixed-rate task wakes, strategy by strategy, in one run.

Theory of operation
-------------------
Every strategy runs the same empty step at ``--rate`` for ``--seconds`` in all, each slice on a
fresh event loop, and records for each tick the wake time (``time.monotonic``, the clock of
every loop here except uvloop's cached millisecond clock) and the tick's deadline. The
strategies take turns in short slices (``--slice``, round-robin, shuffled per round: see
:mod:`hexotica.bench._jitter_schedule`), so that the VM's random stalls fall on all of them
alike instead of deciding the comparison; each strategy's slices are pooled
(:func:`hexotica.bench._jitter_samples.pool`). From those:

- lateness = wake - deadline (percentiles over all its slices' ticks, and the CDF in the plot);
- drift = the trend of lateness (a Theil-Sen slope of per-bin median lateness vs deadline in
  each slice; the median of the slices' slopes times the run's length): how far the run slips
  from its own schedule, insensitive to a stall or a late tick anywhere (the naive loop's
  deadlines are the ideal grid ``start + i * period``, so its slip shows);
- missed = ticks skipped by the overrun policy, summed; CPU = process time / wall time of its
  slices. A hybrid wait is one object for all of a strategy's slices, so the margin it learns
  carries over as it would in one continuous run (its spin is counted per slice).

cyclictest (rt-tests, C) runs the same period as a subprocess, one short invocation per slice,
as the reference for this machine's wake-up latency; its histograms (1 us buckets) give its
percentiles. Progress is drawn only between slices: a refresh thread would disturb what is
being measured.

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
import time
from collections.abc import Callable, Coroutine, Iterator
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

from hexotica.bench._cyclictest import find_cyclictest
from hexotica.bench._jitter_samples import BenchError, Recorder, Result, Slice, pool
from hexotica.bench._jitter_schedule import MIN_SLICE_TICKS, SEED, Slot, rounds_for, schedule
from hexotica.cli import UsageError
from hexotica.cli.options import check_output, check_plot, integer, real, write_output
from hexotica.runtime import (
    FixedRateTask,
    HybridWait,
    precise_loop_factory,
    virtual_loop_factory,
)
from hexotica.runtime.task import WaitArg

#: a strategy's slice: (rate_hz, ticks, SCHED_FIFO priority or None) -> that slice's samples
SliceRun = Callable[[float, int, int | None], Slice]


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
    factory: Callable[[], asyncio.AbstractEventLoop] | None,
    body: Callable[[Recorder, int, float], Coroutine[Any, Any, Any]],
    wait: HybridWait | None,
    rate: float,
    ticks: int,
    fifo: int | None,
) -> Slice:
    """One slice of ``ticks`` ticks on a fresh loop (``wait``: the strategy's hybrid wait)."""
    rec = Recorder(ticks)
    spin0 = 0.0 if wait is None else wait.spin_time
    with asyncio.Runner(loop_factory=factory) as runner:
        runner.run(asyncio.sleep(0))  # create the loop outside the measured interval
        with _scheduled(fifo):
            cpu0, wall0 = time.process_time(), time.monotonic()
            out = runner.run(body(rec, ticks, 1 / rate))
            cpu_s, wall_s = time.process_time() - cpu0, time.monotonic() - wall0
    missed = out.stats.missed if isinstance(out, FixedRateTask) else 0
    result = rec.slice(cpu_s, wall_s, None if body is _naive else missed)
    if wait is not None:
        result.spin_s, result.margin = wait.spin_time - spin0, wait.margin
    return result


def _uvloop_factory() -> Callable[[], asyncio.AbstractEventLoop] | None:
    try:
        import uvloop
    except ImportError:
        return None
    factory: Callable[[], asyncio.AbstractEventLoop] = uvloop.new_event_loop
    return factory


def _strategies() -> list[tuple[str, SliceRun, str]]:
    """(name, slice runner, note) of every strategy available here, in the table's order."""

    def plan(
        name: str,
        factory: Callable[[], asyncio.AbstractEventLoop] | None,
        body: Callable[[Recorder, int, float], Coroutine[Any, Any, Any]],
        wait: HybridWait | None = None,
    ) -> tuple[str, SliceRun, str]:
        def run_slice(rate: float, ticks: int, fifo: int | None) -> Slice:
            return _measure(factory, body, wait, rate, ticks, fifo)

        return name, run_slice, ""

    # One HybridWait per hybrid strategy for the whole run (what "auto" would pick on the
    # precise loop, kept across slices so that its adaptive margin is not relearnt in each).
    precise_wait, hybrid_wait = HybridWait(), HybridWait()
    plans = [
        plan("naive-sleep", None, _naive),
        plan("absolute-default-loop", None, _absolute),
        plan("hexotica-default", None, _fixed_rate("auto")),
        plan("hexotica-precise", precise_loop_factory, _fixed_rate(precise_wait), precise_wait),
        # Not one of issue 3's names: the hybrid wait inside an ordinary (epoll) loop.
        plan("hexotica-hybrid-default-loop", None, _fixed_rate(hybrid_wait), hybrid_wait),
    ]
    uv = _uvloop_factory()
    if uv is not None:
        plans.append(plan("uvloop", uv, _absolute))
    cyclictest = find_cyclictest()
    if cyclictest is not None:
        plans.append(("cyclictest", cyclictest, "C reference (rt-tests)"))
    return plans


def _run_interleaved(
    plans: list[tuple[str, SliceRun, str]],
    slots: list[Slot],
    rate: float,
    fifo: int | None,
    on_slot: Callable[[Slot], None],
) -> list[Result]:
    """Run ``slots`` in order (``on_slot`` before each), and pool each strategy's slices."""
    slices: list[list[Slice]] = [[] for _ in plans]
    for slot in slots:
        on_slot(slot)
        slices[slot.strategy].append(plans[slot.strategy][1](rate, slot.ticks, fifo))
    pairs = zip(plans, slices, strict=True)
    return [pool(name, got, note) for (name, _, note), got in pairs if got]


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
        help="run time of each strategy, in all of its slices (default 3)",
    )
    add(
        "--slice",
        type=real(0, lo_open=True),
        default=0.25,
        metavar="S",
        help="about how long each strategy runs before the next takes its turn (default 0.25)",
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
    if round(args.rate * args.slice) < MIN_SLICE_TICKS and args.slice < args.seconds:
        raise UsageError(
            f"--rate {args.rate:g} --slice {args.slice:g} is {args.rate * args.slice:g} ticks "
            f"per slice; at least {MIN_SLICE_TICKS} are needed (raise --slice or --rate)"
        )
    check_output(args.json, "--json")
    check_plot(args.plot, "--plot")
    if args.plot and importlib.util.find_spec("matplotlib") is None:
        raise UsageError("--plot needs matplotlib, which is not installed: "
                         "pip install 'hexotica[plots]'")
    console = Console() if Console().is_terminal else Console(width=132)
    plans = _strategies()
    slots = schedule(len(plans), args.rate, args.seconds, args.slice)
    rounds = rounds_for(args.rate, args.seconds, args.slice)
    columns = (TextColumn("[bold]jitter[/] {task.description}"), BarColumn(), MofNCompleteColumn())
    with Progress(*columns, console=console, auto_refresh=False, transient=True) as progress:
        job = progress.add_task("", total=len(slots) + (1 if args.virtual_seconds > 0 else 0))

        def on_slot(slot: Slot) -> None:
            if slot is not slots[0]:
                progress.advance(job)
            name = plans[slot.strategy][0]
            progress.update(job, description=f"round {slot.round + 1}/{rounds} {name}")
            progress.refresh()

        results = _run_interleaved(plans, slots, args.rate, args.fifo, on_slot)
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
        "schedule": {
            "slices": rounds,
            "slice_s": round(args.seconds / rounds, 6),
            "order": f"round-robin, shuffled per round (seed {SEED})",
        },
        "strategies": [r.as_dict() for r in results],
        "virtual_time": virtual,
        "machine": {"python": platform.python_version(), "platform": platform.platform()},
    }
    doc["targets"] = print_report(console, doc)
    write_output(args.json, json.dumps(doc, indent=2) + "\n")
    console.print(f"wrote {args.json}")
    if args.plot:
        plot = args.plot
        write_output(plot, lambda path: write_plot(path, results, args.rate, args.seconds, rounds))
        console.print(f"wrote {args.plot}")
    return 0
