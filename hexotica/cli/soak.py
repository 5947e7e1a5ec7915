"""``hexotica soak``: fault campaigns, many simulated walks per fault setting, in parallel.

``--seeds N`` walks (seeds 0..N-1) per ``--faults SPEC`` (repeatable; ``hexotica walk``'s
syntax) plus the fault-free baseline of each seed, each a ``--seconds`` walk on virtual time
(:mod:`hexotica.node.soak`), in ``--workers K`` worker processes, or on a Dask distributed
cluster with ``--dask ADDRESS`` (``pip install 'hexotica[dask]'``). A progress bar counts the
walks. Then a table, per setting: the distance from the simulated feet relative to the same
seed's fault-free walk (median, 5th percentile), walks aborted, retries, the longest silence of a
slave that then answered, and the exactly-once check (commands executed twice, or acknowledged
and not executed). ``--json FILE`` writes it all, ``--plot FILE`` draws the distance against
the fault rate.

Exit status: 0 when the campaign ran (aborted walks are a result, not an error); 1 when the
exactly-once check found a defect or a fault-free walk failed, or the Dask scheduler did not
answer within 5 s; 2 for bad options (a ``--dask`` address that is empty or of an unknown
scheme among them); 130 on Ctrl-C, 143 on SIGTERM, either way with every worker process ended
first (:func:`hexotica.node.soak.run_jobs`).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hexotica.cli import UsageError
from hexotica.cli.ending import sigterm_raises
from hexotica.cli.options import (
    add_physics_option,
    check_output,
    check_physics,
    integer,
    real,
    write_output,
)

if TYPE_CHECKING:
    from hexotica.node.soak import Outcome, SettingReport

NO_MATPLOTLIB = "matplotlib is not installed: pip install 'hexotica[plots]'"
NO_DASK = "--dask needs the distributed package: pip install 'hexotica[dask]'"
#: the settings run when no --faults is given
DEFAULT_FAULTS = ("ber=1e-3", "drop=1e-2", "garbage=100", "ber=3e-3", "drop=3e-2", "garbage=500")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", type=integer(1, 100_000), default=10, metavar="N",
                        help="walks per setting, seeds 0..N-1 (default 10)")
    parser.add_argument("--faults", action="append", metavar="SPEC",
                        help="a fault setting, e.g. ber=1e-3 or drop=1e-2,garbage=50; "
                        "repeatable (default: " + "; ".join(DEFAULT_FAULTS) + ")")
    parser.add_argument("--seconds", type=real(0.0, 3600.0, lo_open=True), default=20.0,
                        metavar="S", help="simulated seconds per walk (default 20)")
    parser.add_argument("--gait", choices=("tripod", "ripple"), default="tripod",
                        help="the gait (default: tripod)")
    parser.add_argument("--give-up", type=real(0.0, 60.0), metavar="S",
                        help="the master's give-up silence (default: the robot description's; "
                        "0: after one request's attempts)")
    parser.add_argument("--robot", type=Path, metavar="FILE",
                        help="robot description (default: the packaged one)")
    parser.add_argument("--workers", type=integer(0, 256), metavar="K",
                        help="worker processes (default: one per CPU; 0: in this process)")
    parser.add_argument("--dask", metavar="ADDRESS",
                        help="run the walks on this Dask scheduler (tcp://HOST:PORT) instead; "
                        "it is given 5 s to answer")
    parser.add_argument("--json", type=Path, metavar="FILE", help="write the results as JSON")
    parser.add_argument("--plot", type=Path, metavar="FILE",
                        help="draw the distance against the fault rate (png, pdf, svg)")
    add_physics_option(parser)


def _check(args: argparse.Namespace) -> list[str]:
    from hexotica.devices import BusFaults

    check_physics(args)
    settings = list(args.faults or DEFAULT_FAULTS)
    for spec in settings:
        try:
            BusFaults.parse(spec)
        except ValueError as exc:
            raise UsageError(f"--faults {spec!r}: {exc}") from None
    check_output(args.json, "--json")
    if args.plot is not None:
        if importlib.util.find_spec("matplotlib") is None:
            raise UsageError(f"--plot: {NO_MATPLOTLIB}")
        from matplotlib.figure import Figure

        kinds = Figure().canvas.get_supported_filetypes()
        if args.plot.suffix.lstrip(".").lower() not in kinds:
            raise UsageError(f"--plot {args.plot}: the name must end in one of "
                             + ", ".join(f".{k}" for k in sorted(kinds)))
        check_output(args.plot, "--plot")
    if args.dask is not None:
        _check_dask(args.dask)
    if args.robot is not None:
        from hexotica.control import description

        description.load(args.robot)  # a bad file is one line now, not one per worker
    return settings


def _check_dask(address: str) -> None:
    """Refuse now an address no scheduler can have: empty, an unknown scheme, no host."""
    if importlib.util.find_spec("distributed") is None:
        raise UsageError(NO_DASK)
    if not address.strip():
        raise UsageError("--dask: give the scheduler's address, e.g. tcp://HOST:8786")
    from distributed.comm import registry
    from distributed.comm.addressing import parse_address

    try:
        scheme, location = parse_address(address)
        registry.get_backend(scheme)
    except ValueError as exc:
        raise UsageError(f"--dask {address!r}: {exc}") from None
    if not location.strip() or location.startswith(":"):
        raise UsageError(f"--dask {address!r}: no host in the address, e.g. tcp://HOST:8786")


def run(args: argparse.Namespace) -> int:
    settings = _check(args)
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from hexotica.node.soak import campaign, run_jobs, summarise

    jobs = campaign(settings, range(args.seeds), seconds=args.seconds, gait=args.gait,
                    give_up=args.give_up, robot=None if args.robot is None else str(args.robot),
                    physics=args.physics)
    workers = (os.cpu_count() or 1) if args.workers is None else args.workers
    err = Console(stderr=True)
    where = f"Dask at {args.dask}" if args.dask else f"{workers} worker processes"
    err.print(f"hexotica soak: {len(jobs)} walks of {args.seconds:g} s ({args.seeds} seeds x "
              f"{len(jobs) // args.seeds} settings, baseline included) on {where}", markup=False)
    progress = Progress(TextColumn("[bold]soak"), BarColumn(bar_width=30), MofNCompleteColumn(),
                        TextColumn("{task.fields[info]}"), TimeElapsedColumn(), console=err,
                        transient=True, disable=not err.is_terminal)

    with progress:
        bar = progress.add_task("soak", total=len(jobs), info="")

        def tick(o: Outcome) -> None:
            state = "aborted" if o.aborted else f"{o.plant_distance_m * 100:.1f} cm"
            progress.update(bar, advance=1,
                            info=f"{o.job.faults or 'none'} seed {o.job.seed}: {state}")

        with sigterm_raises():  # (run_jobs ends its workers on the way out, as on Ctrl-C)
            outcomes = run_jobs(jobs, workers=workers, dask=args.dask, progress=tick)
    reports = summarise(outcomes)
    console = Console()
    if not console.is_terminal:  # a file or a pipe: room for the whole table
        console = Console(width=120)
    print_table(reports, console, args.seconds)
    if args.json is not None:
        doc = {"seconds": args.seconds, "seeds": args.seeds, "gait": args.gait,
               "give_up_s": outcomes[0].give_up_s, "reply_margin_s": outcomes[0].reply_margin_s,
               "settings": [r.as_json() for r in reports],
               "walks": [_walk_json(o) for o in outcomes]}
        write_output(args.json, json.dumps(doc, indent=2) + "\n")
        console.print(f"results: {args.json}")
    if args.plot is not None:
        write_output(args.plot, lambda path: write_plot(reports, path, args.seconds))
        console.print(f"picture: {args.plot}")
    defects = sum(r.check.defects for r in reports)
    base_failed = [f for r in reports if r.faults == "none" for f in r.failures]
    if defects:
        print(f"hexotica: soak: {defects} exactly-once defects, e.g. "
              f"{next(e for r in reports for e in r.check.examples)}", file=sys.stderr)
        return 1
    if base_failed:
        print(f"hexotica: soak: a fault-free walk failed: {base_failed[0]}", file=sys.stderr)
        return 1
    return 0


def _walk_json(o: Outcome) -> dict[str, Any]:
    return {"faults": o.job.faults or "none", "seed": o.job.seed,
            "plant_distance_m": o.plant_distance_m, "distance_m": o.distance_m,
            "failure": o.failure, "steps": o.steps, "transactions": o.transactions,
            "retries": o.retries, "timeouts": o.timeouts, "unreachable": o.unreachable,
            "longest_silence_s": round(o.longest_silence_s, 6), "defects": o.check.defects,
            "wall_seconds": round(o.wall_seconds, 3)}


def _pct(x: float) -> str:
    return "-" if math.isnan(x) else f"{x * 100:.1f}%"


def print_table(reports: list[SettingReport], console: object, seconds: float) -> None:
    """The campaign's table (on ``console``, a rich Console)."""
    from rich.console import Console
    from rich.table import Table

    assert isinstance(console, Console)
    table = Table(title=f"hexotica soak: {seconds:g} s walks; distance from the simulated feet "
                  "against the same seed without faults; retries per walk (median); the "
                  "longest silence a slave broke; exactly-once defects", title_justify="left")
    for name in ("faults", "walks", "median", "p5", "aborted", "retries", "silence",
                 "twice", "acked, not run"):
        table.add_column(name, justify="left" if name == "faults" else "right",
                         no_wrap=True)
    for r in reports:
        c = r.check
        bad = "[red]" if c.defects else ""
        table.add_row(r.faults, str(r.walks), _pct(r.median_relative), _pct(r.p5_relative),
                      str(r.aborted), f"{r.retries_median:g}",
                      f"{r.longest_silence_s * 1000:.0f} ms", f"{bad}{c.double}",
                      f"{bad}{c.acknowledged_not_executed}")
    console.print(table)


def _kind(spec: str) -> tuple[str, float] | None:
    """(fault name, rate) for a setting of one fault; None for none or several."""
    from dataclasses import fields

    from hexotica.devices import BusFaults

    f = BusFaults.parse(spec)
    changed = [(x.name, float(getattr(f, x.name))) for x in fields(f)
               if getattr(f, x.name) != x.default]
    return changed[0] if len(changed) == 1 else None


def write_plot(reports: list[SettingReport], path: Path, seconds: float) -> None:
    """Distance (relative to the baseline) against the fault rate: one panel per fault kind
    (log rate), the settings of several faults together in a last panel."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    panels: dict[str, list[tuple[float, str, SettingReport]]] = {}
    for r in reports:
        if r.faults == "none":
            continue
        kind = _kind(r.faults)
        name, x = kind if kind is not None else ("mixed", float(len(panels.get("mixed", []))))
        panels.setdefault(name, []).append((x, r.faults, r))
    fig = Figure(figsize=(4.0 * max(1, len(panels)), 3.6), layout="constrained")
    axes = fig.subplots(1, max(1, len(panels)), squeeze=False)[0]
    for ax, (name, points) in zip(axes, panels.items(), strict=False):
        points.sort(key=lambda p: p[0])
        xs = [p[0] for p in points]
        med = [p[2].median_relative * 100 for p in points]
        low = [max(0.0, (p[2].median_relative - p[2].p5_relative) * 100) for p in points]
        ax.errorbar(xs, med, yerr=[low, [0.0] * len(points)], marker="o", capsize=3,
                    label="median (bar: 5th percentile)")
        for p in points:
            if p[2].aborted:
                ax.annotate(f"{p[2].aborted} aborted", (p[0], p[2].median_relative * 100),
                            textcoords="offset points", xytext=(4, -12), fontsize=7)
        if name == "mixed":
            ax.set_xticks(xs, [p[1] for p in points], rotation=20, fontsize=7)
        else:
            ax.set_xscale("log")
            ax.set_xlabel(name)
        ax.axhline(100.0, color="grey", linewidth=0.8)
        ax.set_ylim(0, 110)
        ax.set_ylabel("distance, % of fault-free")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    fig.suptitle(f"hexotica soak: {reports[0].walks} seeds x {seconds:g} s walks")
    fig.savefig(path)
