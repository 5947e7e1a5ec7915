"""``hexotica bench jitter``: how late a fixed-rate task wakes, strategy by strategy, in one run.

Theory of operation
-------------------
Every strategy runs the same empty step at ``--rate`` for ``--seconds`` on a fresh event loop,
one after the other, and records for each tick the wake time (``time.monotonic``, the clock of
every loop here except uvloop's cached millisecond clock) and the tick's deadline. From those:

- lateness = wake - deadline (percentiles, and the CDF in the plot);
- drift = the trend of lateness over the run (the slope between the median lateness of its
  first and of its last tenth, times the run's length): how far the run slipped from its own
  schedule, insensitive to a late tick at either end (the naive loop's deadlines are the ideal
  grid ``start + i * period``, so its slip shows);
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
import json
import math
import os
import platform
import re
import resource
import shutil
import subprocess
import time
from array import array
from collections.abc import Callable, Coroutine, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

from hexotica.errors import HexoticaError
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

#: the targets of issue 3 for hexotica-precise, checked in the same run
TARGET_P50_US = 20.0
TARGET_CPU_PCT = 25.0
VIRTUAL_TARGET_TICKS_PER_S = 100_000

Floats = npt.NDArray[np.float64]


class BenchError(HexoticaError):
    """The benchmark could not run (a peer failed, an output could not be written)."""


@dataclass
class Result:
    name: str
    lateness: Floats  # seconds, one per tick
    drift: float | None  # seconds
    missed: int | None
    cpu: float  # fraction of one core
    note: str = ""

    def as_dict(self) -> dict[str, Any]:
        p50, p99, p999 = np.percentile(self.lateness, [50, 99, 99.9]).tolist()
        return {
            "name": self.name,
            "p50_us": round(p50 * 1e6, 2),
            "p99_us": round(p99 * 1e6, 2),
            "p999_us": round(p999 * 1e6, 2),
            "max_us": round(float(self.lateness.max()) * 1e6, 2),
            "drift_us": None if self.drift is None else round(self.drift * 1e6, 2),
            "missed": self.missed,
            "cpu_pct": round(self.cpu * 100, 1),
            "ticks": int(self.lateness.size),
            "early_pct": round(float(np.mean(self.lateness < 0)) * 100, 2),
            "note": self.note,
        }


class _Recorder:
    """Wake times and deadlines in preallocated arrays (the hot path appends two floats)."""

    def __init__(self, n: int) -> None:
        self.wake = array("d", bytes(8 * n))
        self.deadline = array("d", bytes(8 * n))
        self.n = 0

    def add(self, wake: float, deadline: float) -> None:
        self.wake[self.n] = wake
        self.deadline[self.n] = deadline
        self.n += 1

    def result(self, name: str, cpu: float, missed: int | None, note: str = "") -> Result:
        wake = np.frombuffer(self.wake, dtype=np.float64)[: self.n]
        deadline = np.frombuffer(self.deadline, dtype=np.float64)[: self.n]
        lateness = wake - deadline
        return Result(name, lateness, _drift(deadline, lateness), missed, cpu, note)


def _drift(deadline: Floats, lateness: Floats) -> float:
    m = max(1, lateness.size // 10)
    x0, x1 = np.median(deadline[:m]), np.median(deadline[-m:])
    if x1 <= x0:
        return 0.0
    slope = (np.median(lateness[-m:]) - np.median(lateness[:m])) / (x1 - x0)
    return float(slope * (deadline[-1] - deadline[0]))


#: a strategy: (rate_hz, seconds, SCHED_FIFO priority or None) -> its result, None if absent
Plan = Callable[[float, float, int | None], Result | None]


# -- the strategies ------------------------------------------------------------------------------


async def _naive(rec: _Recorder, n: int, period: float) -> None:
    start = time.monotonic()
    for i in range(n):
        rec.add(time.monotonic(), start + i * period)
        await asyncio.sleep(period)


async def _absolute(rec: _Recorder, n: int, period: float) -> None:
    start = time.monotonic() + period
    for k in range(n):
        deadline = start + k * period
        await asyncio.sleep(deadline - time.monotonic())
        rec.add(time.monotonic(), deadline)


def _fixed_rate(wait: WaitArg) -> Callable[[_Recorder, int, float], Any]:
    async def main(rec: _Recorder, n: int, period: float) -> FixedRateTask:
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
    body: Callable[[_Recorder, int, float], Coroutine[Any, Any, Any]],
    rate: float,
    seconds: float,
    fifo: int | None,
) -> Result:
    n = max(2, round(rate * seconds))
    rec = _Recorder(n)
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


_HIST_LINE = re.compile(r"^(\d+)\s+(\d+)\s*$")


def parse_cyclictest(output: str) -> tuple[Floats, float]:
    """Samples (seconds, 1 us resolution) from ``cyclictest -q -h MAX`` output, and its max.

    Overflows (latencies beyond the histogram) are counted at the reported maximum, an upper
    bound, so percentiles above the histogram's range read high, never low.
    """
    buckets, counts = [], []
    max_us = overflows = 0
    for line in output.splitlines():
        if m := _HIST_LINE.match(line):
            buckets.append(int(m[1]))
            counts.append(int(m[2]))
        elif line.startswith("# Max Latencies:"):
            max_us = max(int(v) for v in line.split(":")[1].split())
        elif line.startswith("# Histogram Overflows:"):
            overflows = sum(int(v) for v in line.split(":")[1].split())
    if not buckets or sum(counts) + overflows == 0:
        raise BenchError("cyclictest printed no histogram")
    samples = np.repeat(np.array(buckets, dtype=np.float64), counts)
    samples = np.concatenate((samples, np.full(overflows, float(max_us))))
    return samples * 1e-6, max_us * 1e-6


def _cyclictest(rate: float, seconds: float, fifo: int | None) -> Result | None:
    exe = shutil.which("cyclictest")
    if exe is None:
        return None
    period_us = max(1, round(1e6 / rate))
    loops = max(2, round(rate * seconds))
    cmd = [exe, "-m", "-q", "-t1", f"-i{period_us}", f"-l{loops}", "-h10000"]
    if fifo is not None:
        cmd.append(f"-p{fifo}")
    before, wall0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=3 * seconds + 30)
    if proc.returncode != 0 and "-m" in cmd:  # mlockall needs privileges: try without
        cmd.remove("-m")
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=3 * seconds + 30)
    if proc.returncode != 0:
        raise BenchError(f"cyclictest failed ({proc.returncode}): {proc.stderr.strip()[:200]}")
    after, wall = resource.getrusage(resource.RUSAGE_CHILDREN), time.monotonic() - wall0
    cpu = (after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime) / wall
    samples, _ = parse_cyclictest(proc.stdout)
    return Result("cyclictest", samples, None, None, cpu, "C reference (rt-tests)")


def _strategies() -> list[tuple[str, Plan]]:
    def plan(
        name: str,
        factory: Callable[[], asyncio.AbstractEventLoop] | None,
        body: Callable[[_Recorder, int, float], Coroutine[Any, Any, Any]],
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
        plans.append(("cyclictest", _cyclictest))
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


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _priority(text: str) -> int:
    if not (text.isdigit() and 1 <= int(text) <= 99):
        raise argparse.ArgumentTypeError(f"a SCHED_FIFO priority is 1..99, got {text!r}")
    return int(text)


def _non_negative(text: str) -> float:
    if text.strip() in ("0", "0.0"):
        return 0.0
    return _positive(text)


def configure(parser: argparse.ArgumentParser) -> None:
    add = parser.add_argument
    add("--rate", type=_positive, default=1000.0, metavar="HZ", help="tick rate (default 1000)")
    add(
        "--seconds",
        type=_positive,
        default=3.0,
        metavar="S",
        help="run time of each strategy (default 3)",
    )
    add("--json", type=Path, metavar="FILE", help="write the results as JSON")
    add("--plot", type=Path, metavar="FILE", help="write the lateness CDFs (PNG)")
    add(
        "--fifo",
        type=_priority,
        metavar="PRIO",
        help="measure under SCHED_FIFO at this priority (1-99), cyclictest too; needs root",
    )
    add(
        "--virtual-seconds",
        type=_non_negative,
        default=20.0,
        metavar="S",
        help="simulated seconds for the virtual-time section (default 20; 0 skips it)",
    )


def run(args: argparse.Namespace) -> int:
    from hexotica.bench._jitter_report import print_report, write_plot

    if args.rate > 20_000:
        raise BenchError(f"--rate {args.rate:g} Hz is beyond what an asyncio loop can time")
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
    if args.json:
        _write(args.json, json.dumps(doc, indent=2) + "\n")
        console.print(f"wrote {args.json}")
    if args.plot:
        try:
            args.plot.parent.mkdir(parents=True, exist_ok=True)
            write_plot(args.plot, results, args.rate, args.seconds)
        except OSError as exc:
            raise BenchError(f"cannot write {args.plot}: {exc.strerror}") from exc
        console.print(f"wrote {args.plot}")
    return 0


def _write(path: Path, text: str) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    except OSError as exc:
        raise BenchError(f"cannot write {path}: {exc.strerror}") from exc
