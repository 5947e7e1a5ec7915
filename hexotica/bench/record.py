"""``hexotica bench record``: what recording costs a simulated walk, and what it writes.

The same seeded walk (tripod, the packaged robot, virtual time) runs three ways, alternating
in one process (``--rounds`` rounds, the order shuffled per round, so all share the
machine's stalls): plain; with consumers that drain the robot's two feeds and drop what they
get (what the robot spends making snapshots and reporting transactions); with ``--record``.
The figure is the walk's speed, simulated seconds per wall second (and per CPU second of the
process, which other load on the machine disturbs less), from entering the recorder (or not)
to leaving it, file closed: the headline is the ratio recorded / plain. The last recording's
size and messages per topic are printed too.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import platform
import random
import statistics
import tempfile
import time
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

from hexotica.cli.options import check_output, real, write_output

#: plain: no consumer; feeds: both feeds drained and dropped; record: --record
MODES = ("plain", "feeds", "record")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=real(0.5, 600.0), default=10.0, metavar="S",
                        help="simulated seconds per walk (default: 10)")
    parser.add_argument("--rounds", type=int, default=5, metavar="N",
                        help="pairs of walks, with and without (default: 5)")
    parser.add_argument("--gait", default="tripod", help="the gait (default: tripod)")
    parser.add_argument("--json", type=Path, default=Path("bench-record.json"), metavar="FILE",
                        help="where to write the results (default ./bench-record.json)")
    parser.add_argument("--seed", type=int, default=0)


@contextlib.asynccontextmanager
async def _feeds_only(robot: Any) -> AsyncIterator[None]:
    """Consumers of both feeds that drop what they get: the robot's side of the cost."""

    async def drop(feed: AsyncIterator[Any]) -> None:
        async for _ in feed:
            pass

    tasks = [asyncio.create_task(drop(robot.telemetry())),
             asyncio.create_task(drop(robot.transactions()))]
    try:
        yield
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.wait(tasks)


async def _walk(seconds: float, gait: str, seed: int, mode: str,
                path: Path) -> dict[str, Any]:
    import hexotica
    from hexotica.record import Recorder

    async with hexotica.simulated_robot(seed=seed) as robot:
        t0, cpu0 = time.perf_counter(), time.process_time()
        sim0 = robot.now
        rec: Any = {"plain": contextlib.nullcontext(), "feeds": _feeds_only(robot),
                    "record": Recorder(robot, path)}[mode]
        async with rec:
            await robot.walk(gait)
            await robot.wait(seconds=seconds)
        wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
        sim = robot.now - sim0
        recorded = mode == "record"
        size = path.stat().st_size if recorded else 0  # noqa: ASYNC240 (after the run)
        out: dict[str, Any] = {"sim_s": sim, "wall_s": wall, "cpu_s": cpu, "speed": sim / wall,
                               "speed_cpu": sim / cpu,
                               "requests": robot.master_stats.requests}
        if recorded:
            out |= {"writing_ms_per_sim_s": 1e3 * rec.busy / sim,
                    "snapshots": rec.snapshots, "transactions": rec.transactions,
                    "messages": dict(sorted(rec.counts.items())), "bytes": size}
        return out


def measure(seconds: float, rounds: int, gait: str, seed: int) -> dict[str, Any]:
    from hexotica.runtime import run_virtual

    rng = random.Random(seed)
    runs: dict[str, list[dict[str, Any]]] = {mode: [] for mode in MODES}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        for _ in range(rounds):
            order = list(MODES)
            rng.shuffle(order)
            for mode in order:
                runs[mode].append(run_virtual(_walk(seconds, gait, seed, mode, path)))
    speed = {mode: statistics.median(r["speed"] for r in rs) for mode, rs in runs.items()}
    cpu = {mode: statistics.median(r["speed_cpu"] for r in rs) for mode, rs in runs.items()}
    last = runs["record"][-1]
    return {
        "benchmark": "record", "seconds": seconds, "rounds": rounds, "gait": gait,
        "python": platform.python_version(), "machine": platform.machine(),
        "speed_plain": speed["plain"], "speed_record": speed["record"],
        "ratio_record_over_plain": speed["record"] / speed["plain"],
        "speed_cpu_plain": cpu["plain"], "speed_cpu_record": cpu["record"],
        "ratio_cpu_record_over_plain": cpu["record"] / cpu["plain"],
        "speed_feeds": speed["feeds"], "speed_cpu_feeds": cpu["feeds"],
        "ratio_feeds_over_plain": speed["feeds"] / speed["plain"],
        "ratio_cpu_feeds_over_plain": cpu["feeds"] / cpu["plain"],
        # CPU ms per simulated second that each part adds
        "cpu_ms_per_sim_s_feeds": 1e3 * (1 / cpu["feeds"] - 1 / cpu["plain"]),
        "cpu_ms_per_sim_s_writing": 1e3 * (1 / cpu["record"] - 1 / cpu["feeds"]),
        # measured inside the recorder: its CPU time writing, per simulated second
        "writing_ms_per_sim_s": statistics.median(r["writing_ms_per_sim_s"]
                                                  for r in runs["record"]),
        "plain_ms_per_sim_s": 1e3 / speed["plain"],
        "file_bytes": last["bytes"], "bytes_per_sim_s": last["bytes"] / last["sim_s"],
        "messages": last["messages"], "snapshots": last["snapshots"],
        "transactions": last["transactions"], "requests": last["requests"], "runs": runs,
    }


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from hexotica.cli import UsageError

    if args.rounds < 1:
        raise UsageError(f"--rounds must be at least 1, got {args.rounds}")
    check_output(args.json, "--json")
    res = measure(args.seconds, args.rounds, args.gait, args.seed)
    console = Console()
    table = Table(title=f"{args.seconds:g} s {args.gait} walk, virtual time, "
                  f"median of {args.rounds}")
    for col in ("run", "sim s per wall s", "vs plain", "sim s per CPU s", "vs plain "):
        table.add_column(col, justify="left" if col == "run" else "right")
    table.add_row("plain", f"{res['speed_plain']:.2f}", "1.00", f"{res['speed_cpu_plain']:.2f}",
                  "1.00")
    table.add_row("feeds only", f"{res['speed_feeds']:.2f}", f"{res['ratio_feeds_over_plain']:.2f}",
                  f"{res['speed_cpu_feeds']:.2f}", f"{res['ratio_cpu_feeds_over_plain']:.2f}")
    table.add_row("--record", f"{res['speed_record']:.2f}", f"{res['ratio_record_over_plain']:.2f}",
                  f"{res['speed_cpu_record']:.2f}", f"{res['ratio_cpu_record_over_plain']:.2f}")
    console.print(table)
    console.print(f"per simulated second: the plain walk {res['plain_ms_per_sim_s']:.0f} ms wall; "
                  f"CPU added by the robot's feeds (a snapshot per tick, every transaction) "
                  f"{res['cpu_ms_per_sim_s_feeds']:.1f} ms, by the recorder "
                  f"{res['cpu_ms_per_sim_s_writing']:.1f} ms; the recorder's writing timed (CPU) "
                  f"inside it {res['writing_ms_per_sim_s']:.1f} ms")
    topics = Table(title=f"the recording: {res['file_bytes'] / 1e6:.2f} MB "
                   f"({res['bytes_per_sim_s'] / 1e3:.0f} kB per simulated second)")
    topics.add_column("topic")
    topics.add_column("messages", justify="right")
    for topic, n in res["messages"].items():
        topics.add_row(topic, str(n))
    console.print(topics)
    console.print(f"snapshots {res['snapshots']}, transactions {res['transactions']} "
                  f"(the master's requests: {res['requests']})")
    write_output(args.json, json.dumps(res, indent=2) + "\n")
    console.print(f"wrote {args.json}")
    return 0
