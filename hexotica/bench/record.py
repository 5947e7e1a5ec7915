"""``hexotica bench record``: what recording costs a simulated walk, and what it writes.

The same seeded walk (tripod, the packaged robot, virtual time) runs with and without
``--record``, alternating in one process (``--rounds`` pairs, the order shuffled per round,
so both share the machine's stalls). The figure is the walk's speed, simulated seconds per
wall second (and per CPU second of the process, which other load on the machine disturbs
less), from entering the recorder (or not) to leaving it, file closed: the headline is the
ratio recorded / plain. The last recording's size and messages per topic are printed too.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import platform
import random
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from hexotica.cli.options import check_output, real, write_output

HELP = "cost of --record on a simulated walk (sim s per wall s, with and without); file size"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=real(0.5, 600.0), default=10.0, metavar="S",
                        help="simulated seconds per walk (default: 10)")
    parser.add_argument("--rounds", type=int, default=5, metavar="N",
                        help="pairs of walks, with and without (default: 5)")
    parser.add_argument("--gait", default="tripod", help="the gait (default: tripod)")
    parser.add_argument("--json", type=Path, default=Path("bench-record.json"), metavar="FILE",
                        help="where to write the results (default ./bench-record.json)")
    parser.add_argument("--seed", type=int, default=0)


async def _walk(seconds: float, gait: str, seed: int, path: Path | None) -> dict[str, Any]:
    import hexotica
    from hexotica.record import Recorder

    async with hexotica.simulated_robot(seed=seed) as robot:
        t0, cpu0 = time.perf_counter(), time.process_time()
        sim0 = robot.now
        rec: Any = Recorder(robot, path) if path is not None else contextlib.nullcontext()
        async with rec:
            await robot.walk(gait)
            await robot.wait(seconds=seconds)
        wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
        sim = robot.now - sim0
        size = path.stat().st_size if path is not None else 0  # noqa: ASYNC240 (after the run)
        out: dict[str, Any] = {"sim_s": sim, "wall_s": wall, "cpu_s": cpu, "speed": sim / wall,
                               "speed_cpu": sim / cpu,
                               "requests": robot.master_stats.requests}
        if path is not None:
            out |= {"snapshots": rec.snapshots, "transactions": rec.transactions,
                    "messages": dict(sorted(rec.counts.items())), "bytes": size}
        return out


def measure(seconds: float, rounds: int, gait: str, seed: int) -> dict[str, Any]:
    from hexotica.runtime import run_virtual

    rng = random.Random(seed)
    runs: dict[str, list[dict[str, Any]]] = {"plain": [], "record": []}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        for _ in range(rounds):
            order = ["plain", "record"]
            rng.shuffle(order)
            for mode in order:
                target = path if mode == "record" else None
                runs[mode].append(run_virtual(_walk(seconds, gait, seed, target)))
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
    table.add_row("--record", f"{res['speed_record']:.2f}", f"{res['ratio_record_over_plain']:.2f}",
                  f"{res['speed_cpu_record']:.2f}", f"{res['ratio_cpu_record_over_plain']:.2f}")
    console.print(table)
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
