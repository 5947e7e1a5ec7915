"""``hexotica bench faults``: how far the robot walks on a noisy line, before and after.

Theory of operation
-------------------
Simulated tripod walks (:mod:`hexotica.node.soak`'s jobs, on virtual time, so every walk
replays exactly from its seed) at a range of bus fault rates, the same seeds for every row and
every master policy, in worker processes. Three policies, in the same run:

- ``before``: the master as it was: a slave is given up after one request's four attempts
  (``give_up=0``), with the 20 ms reply margin meant for USB adapters;
- ``margin``: the same give-up rule with the simulated line's 2 ms margin (the part of the
  change that is only about the margin);
- ``after``: the silence window (a slave is given up only after 0.5 s without any valid reply)
  with the 2 ms margin: what ``hexotica walk`` does now.

The headline is each row's distance from the simulated feet (``plant_distance_m``) as a share
of the same seed's fault-free walk under the same policy, and how many walks ended early (exit
1 of ``hexotica walk``). The targets of issue 11 are checked on the ``after`` policy: at
ber=1e-3, drop=1e-2 and garbage=100 every walk reaches 90% and exits 0; at ber=3e-3, drop=3e-2
and garbage=500 every walk reaches 50% and exits 0.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from hexotica.cli.options import check_output, integer, real, write_output
from hexotica.node.simulated import SIM_MARGIN
from hexotica.node.soak import Job, Outcome, run_jobs
from hexotica.proto.wire import DEFAULT_GIVE_UP

#: name -> (give_up s, margin s)
POLICIES: dict[str, tuple[float, float]] = {
    "before": (0.0, 0.020),
    "margin": (0.0, SIM_MARGIN),
    "after": (DEFAULT_GIVE_UP, SIM_MARGIN),
}
SETTINGS = (
    "ber=1e-4", "ber=1e-3", "ber=3e-3",
    "drop=1e-3", "drop=1e-2", "drop=3e-2",
    "garbage=20", "garbage=100", "garbage=500",
    "jitter=0.05",
    "ber=1e-3,drop=1e-2,garbage=100",
)
#: setting -> the least share of the fault-free distance every ``after`` walk must reach
TARGETS = {
    "ber=1e-3": 0.9, "drop=1e-2": 0.9, "garbage=100": 0.9,
    "ber=3e-3": 0.5, "drop=3e-2": 0.5, "garbage=500": 0.5,
}


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=real(0.0, 3600.0, lo_open=True), default=20.0,
                        metavar="S", help="simulated seconds per walk (default 20)")
    parser.add_argument("--seeds", type=integer(1, 1000), default=2, metavar="N",
                        help="walks per row and policy, seeds 0..N-1 (default 2)")
    parser.add_argument("--workers", type=integer(0, 256), metavar="K",
                        help="worker processes (default: one per CPU; 0: in this process)")
    parser.add_argument("--settings", nargs="+", metavar="SPEC", default=list(SETTINGS),
                        help="the fault settings (default: " + "; ".join(SETTINGS) + ")")
    parser.add_argument("--json", type=Path, default=Path("bench-faults.json"), metavar="FILE",
                        help="where to write the results (default ./bench-faults.json)")


def jobs_for(settings: list[str], seeds: int, seconds: float) -> list[Job]:
    """Every (setting or none, seed, policy) walk, policies interleaved so that a slow machine
    slows them alike."""
    return [
        Job(faults=f, seed=seed, seconds=seconds, give_up=give_up, margin=margin)
        for f in ["", *settings]
        for seed in range(seeds)
        for give_up, margin in POLICIES.values()
    ]


def rows_of(outcomes: list[Outcome], settings: list[str], seeds: int) -> list[dict[str, Any]]:
    """One row per setting: per policy the share of the fault-free distance of each seed, the
    walks that ended early, the retries; and whether the ``after`` walks meet the target."""
    def policy(o: Outcome) -> str:
        return next(n for n, p in POLICIES.items() if p == (o.job.give_up, o.job.margin))

    base = {(policy(o), o.job.seed): o.plant_distance_m for o in outcomes if not o.job.faults}
    rows = []
    for f in ["", *settings]:
        row: dict[str, Any] = {"faults": f or "none"}
        for name in POLICIES:
            walks = sorted((o for o in outcomes if o.job.faults == f and policy(o) == name),
                           key=lambda o: o.job.seed)
            share = [o.plant_distance_m / b if (b := base[name, o.job.seed]) else 0.0
                     for o in walks]
            row[name] = {
                "share": [round(x, 4) for x in share],
                "plant_distance_cm": [round(o.plant_distance_m * 100, 2) for o in walks],
                "aborted": sum(o.aborted for o in walks),
                "retries": [o.retries for o in walks],
                "failures": [o.failure for o in walks if o.failure],
                "defects": sum(o.check.defects for o in walks),
            }
        target = TARGETS.get(f)
        after = row["after"]
        row["target"] = target
        row["meets_target"] = (None if target is None else
                               after["aborted"] == 0 and min(after["share"]) >= target)
        rows.append(row)
    return rows


def _cell(r: dict[str, Any]) -> str:
    share = r["share"]
    lo, hi = round(min(share) * 100), round(max(share) * 100)  # ints: no "-0%"
    text = f"{lo}%" if lo == hi else f"{lo}-{hi}%"
    return text + (f" [red]{r['aborted']} exit 1" if r["aborted"] else "")


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    from hexotica.devices import BusFaults

    check_output(args.json, "--json")
    for spec in args.settings:
        try:
            BusFaults.parse(spec)
        except ValueError as exc:
            from hexotica.cli import UsageError

            raise UsageError(f"--settings {spec!r}: {exc}") from None
    workers = (os.cpu_count() or 1) if args.workers is None else args.workers
    jobs = jobs_for(args.settings, args.seeds, args.seconds)
    console = Console(width=None if sys.stdout.isatty() else 120)
    with Progress(console=Console(stderr=True), transient=True) as progress:
        bar = progress.add_task(f"{len(jobs)} walks", total=len(jobs))
        outcomes = run_jobs(jobs, workers=workers,
                            progress=lambda o: progress.advance(bar))
    rows = rows_of(outcomes, args.settings, args.seeds)
    base = rows[0]
    table = Table(title=f"tripod, {args.seconds:g} s walks, seeds 0..{args.seeds - 1}: distance "
                  "from the simulated feet as a share of the same seed's fault-free walk "
                  "(range over the seeds)", title_justify="left",
                  caption="before: give up after 4 attempts, 20 ms margin; margin: the same, "
                  "2 ms; after: give up after 0.5 s of silence, 2 ms", caption_justify="left")
    for col in ("faults", "before", "margin", "after", "retries after", "target"):
        table.add_column(col, justify="left" if col == "faults" else "right", no_wrap=True)
    for r in rows:
        target = ("" if r["target"] is None else
                  f"{'[green]met' if r['meets_target'] else '[red]MISSED'} "
                  f">= {r['target'] * 100:.0f}%, exit 0")
        retries = r["after"]["retries"]
        table.add_row(r["faults"], _cell(r["before"]), _cell(r["margin"]), _cell(r["after"]),
                      f"{min(retries)}-{max(retries)}", target)
    console.print(table)
    cm = {name: base[name]["plant_distance_cm"] for name in POLICIES}
    console.print("fault-free distance (cm, by seed): "
                  + "; ".join(f"{n} {', '.join(f'{x:.1f}' for x in v)}" for n, v in cm.items()))
    defects = sum(r[name]["defects"] for r in rows for name in POLICIES)
    console.print(f"exactly-once defects over all {len(outcomes)} walks: {defects}")
    doc = {"seconds": args.seconds, "seeds": args.seeds, "gait": "tripod",
           "policies": {n: {"give_up_s": g, "margin_s": m} for n, (g, m) in POLICIES.items()},
           "rows": rows, "exactly_once_defects": defects,
           "targets_met": all(r["meets_target"] is not False for r in rows)}
    write_output(args.json, json.dumps(doc, indent=2) + "\n")
    console.print(f"wrote {args.json}")
    return 0
