"""``hexotica walk``: the whole simulated robot walks, in one process, on embedded defaults.

SimBus at the robot description's baud, one simulated slave per ``[[slaves]]`` entry, the
master (BusMaster + LegInfo) and the gait (:mod:`hexotica.node.simulation`), on virtual time by
default, so ten simulated seconds take a few wall seconds; ``--realtime`` runs the same on the
precise loop, in real time. A progress line shows simulated time, gait steps and cycles. At the
end it prints a summary, writes the picture (``--plot``, default ``walk.png``) and, with
``--json``, the summary as JSON. Same ``--seed``, same walk.

The robot brakes before the recording and the view close (:func:`~hexotica.cli.ending.
brake_first`); SIGTERM ends the walk as Ctrl-C does (braked, the recording finished), exit 143
(Ctrl-C: 130).

Exit status: 0 when the walk completed; 1 when it failed (a phase timed out, a leg fault, a slave
unreachable, also while setting up: the summary says which, and the picture is still written),
when no step completed ("no step completed in S s"), or when a leg ends the walk with a STOP
error still latched ("ended with a STOP error latched on LEG: ..."); 2 for bad options.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from hexotica.cli import UsageError
from hexotica.cli.ending import brake_first, sigterm_cancels
from hexotica.cli.options import (
    add_physics_option,
    check_output,
    check_physics,
    check_plot,
    check_turn,
    real,
    write_output,
)
from hexotica.cli.recording import add_record_option, check_record, recording
from hexotica.cli.viewing import add_view_option, check_view, viewing
from hexotica.proto import ALPHA_MAX, MAX_SPEED

if TYPE_CHECKING:
    from rich.progress import Progress, TaskID

    from hexotica.control.description import RobotDescription
    from hexotica.node.batch_walk import RobotSim, WalkConfig, WalkResult
    from hexotica.node.robot import Robot

NO_MATPLOTLIB = "matplotlib is not installed: pip install 'hexotica[plots]'"
#: longest walk the command accepts (simulated seconds); the picture keeps every sample
MAX_SECONDS = 3600.0
#: the largest --turn (rad/s): the outer feet would need more than the wire's 255 mm/s
MAX_TURN = 1.0


def configure(parser: argparse.ArgumentParser) -> None:
    from hexotica.control.gaits import WALKING_GAITS

    parser.add_argument("--gait", choices=WALKING_GAITS, default="tripod",
                        help="the gait (default: tripod)")
    parser.add_argument("--seconds", type=float, default=10.0, metavar="S",
                        help="simulated seconds to walk (default: 10)")
    parser.add_argument("--alpha", type=float, default=0.0, metavar="RAD",
                        help="direction of travel, rad counter-clockwise from forward (default 0)")
    from hexotica.node.batch_walk import DEFAULT_SPEED

    parser.add_argument("--speed", type=float, metavar="MM_S",
                        help="stance foot speed = nominal body speed, mm/s (default: "
                        + ", ".join(f"{g} {v:g}" for g, v in DEFAULT_SPEED.items()) + ")")
    parser.add_argument("--turn", type=float, default=0.0, metavar="RAD_S",
                        help="turn while walking, rad/s counter-clockwise (0: straight); with "
                        "--speed 0 it turns in place")
    parser.add_argument("--robot", type=Path, metavar="FILE",
                        help="robot description (default: the packaged one)")
    parser.add_argument("--seed", type=int, default=0, metavar="N",
                        help="seed of the pots' noise, the bus faults, the master's seq")
    parser.add_argument("--realtime", action="store_true",
                        help="run in real time on the precise loop instead of virtual time")
    parser.add_argument("--faults", metavar="SPEC", default="",
                        help="bus faults, e.g. ber=1e-5,drop=1e-4,garbage=2 (see hexotica bus)")
    parser.add_argument("--give-up", type=real(0.0, 60.0), metavar="S",
                        help="seconds a slave may stay silent before the master gives it up "
                        "(default: the robot description's bus.give_up, 0.5; 0: after one "
                        "request's 4 attempts)")
    parser.add_argument("--joint-fault", action="append", default=[], metavar="LEG:JOINT:FAULT@S",
                        help="break a simulated joint during the walk, e.g. "
                        "'MID LEFT:tibia:dead_motor@5' (faults: blocked, pot_disconnected, "
                        "dead_motor, runaway); repeatable")
    parser.add_argument("--plot", type=Path, default=Path("walk.png"), metavar="FILE",
                        help="the picture to write (default: walk.png)")
    parser.add_argument("--json", type=Path, metavar="FILE", help="write the summary as JSON")
    add_record_option(parser)
    add_view_option(parser)
    add_physics_option(parser)


def _config(args: argparse.Namespace) -> WalkConfig:
    from hexotica.devices import BusFaults
    from hexotica.node.batch_walk import WalkConfig

    if not (math.isfinite(args.seconds) and 0 < args.seconds <= MAX_SECONDS):
        raise UsageError(f"--seconds must be in (0, {MAX_SECONDS:g}], got {args.seconds}")
    if not (math.isfinite(args.alpha) and abs(args.alpha) <= ALPHA_MAX):
        raise UsageError(f"--alpha must be within -{ALPHA_MAX}..{ALPHA_MAX} rad, got {args.alpha}")
    turning = math.isfinite(args.turn) and args.turn != 0
    if args.speed is not None and not (math.isfinite(args.speed) and (
            1 <= args.speed <= MAX_SPEED or (turning and args.speed == 0))):
        raise UsageError(f"--speed must be 1..{MAX_SPEED} mm/s (or 0 with --turn), "
                         f"got {args.speed}")
    if not (math.isfinite(args.turn) and abs(args.turn) <= MAX_TURN):
        raise UsageError(f"--turn must be within -{MAX_TURN:g}..{MAX_TURN:g} rad/s, "
                         f"got {args.turn}")
    try:
        faults = BusFaults.parse(args.faults)
    except ValueError as exc:
        raise UsageError(f"--faults: {exc}") from None
    from hexotica.node.batch_walk import JointFaultAt

    names = {f"{m} {side}" for m in ("FRONT", "MID", "REAR") for side in ("RIGHT", "LEFT")}
    joint_faults = []
    for text in args.joint_fault:
        try:
            jf = JointFaultAt.parse(text)
        except ValueError as exc:
            raise UsageError(f"--joint-fault {exc}") from None
        if jf.leg not in names:
            raise UsageError(f"--joint-fault {text!r}: no leg {jf.leg!r}; one of "
                             f"{', '.join(sorted(names))}")
        if jf.at > args.seconds:
            raise UsageError(f"--joint-fault {text!r}: at {jf.at:g} s, after the walk's "
                             f"{args.seconds:g} s")
        joint_faults.append(jf)
    check_plot(args.plot, "--plot")
    check_output(args.json, "--json")
    check_record(args)
    check_view(args)
    check_physics(args)
    if args.view is not None and not args.realtime:
        raise UsageError("--view needs --realtime (on virtual time the walk is over before a "
                         "page has loaded)")
    return WalkConfig(gait=args.gait, seconds=args.seconds, alpha=args.alpha, speed=args.speed,
                      seed=args.seed, faults=faults, turn=args.turn,
                      joint_faults=tuple(joint_faults), give_up=args.give_up,
                      physics=args.physics)


def run(args: argparse.Namespace) -> int:
    cfg = _config(args)
    from hexotica.control import description

    desc = description.load(args.robot)
    check_turn(desc, cfg.gait, cfg.stance_speed, cfg.alpha, cfg.turn)  # drive()'s envelope
    result = _walk(desc, cfg, realtime=args.realtime, record=args.record, view=args.view)
    from rich.console import Console

    console = Console()
    print_summary(result, console, realtime=args.realtime)
    if importlib.util.find_spec("matplotlib") is None:
        console.print(f"picture: not drawn ({NO_MATPLOTLIB})", markup=False)
    else:
        from hexotica.cli.walk_plot import write_plot

        write_output(args.plot, lambda path: write_plot(result, path))
        console.print(f"picture: {args.plot}")
    failure = verdict(result)
    if args.json is not None:
        doc = {**result.summary(), "wall_seconds": round(result.wall_seconds, 3),
               "failure": failure}
        write_output(args.json, json.dumps(doc, indent=2) + "\n")
        console.print(f"summary: {args.json}")
    if failure is not None:
        print(f"hexotica: walk failed: {failure}", file=sys.stderr)
        return 1
    return 0


def verdict(result: WalkResult) -> str | None:
    """Why the walk failed, or None.

    The simulation's failure; else the legs that end the walk stopped by a STOP error still
    latched (the gait had not resumed them): the robot did not end walking, whatever distance
    it covered. A leg the robot took out of service (``legs_lost``: it walked on without it)
    and a FATAL error are the simulation's to judge.
    """
    if result.failure is not None:
        return result.failure
    from hexotica.control.latch import display
    from hexotica.proto import Severity

    lost = {name for _, name, _ in result.legs_lost}
    stopped = [f"{name}: {display(rec)}" for name, rec in result.latched_at_end
               if rec.severity == Severity.STOP and name not in lost]
    if stopped:
        return "ended with a STOP error latched on " + "; ".join(stopped)
    return None


@asynccontextmanager
async def _around(robot: Robot, record: Path | None,
                  view: tuple[str, int] | None) -> AsyncIterator[None]:
    """What runs beside the walk: the recording and the live view (each only if asked for),
    left after the robot has braked."""
    async with recording(robot, record), viewing(robot, view), brake_first(robot):
        yield


def _walk(desc: RobotDescription, cfg: WalkConfig, *, realtime: bool,
          record: Path | None = None, view: tuple[str, int] | None = None) -> WalkResult:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from hexotica.node.batch_walk import RobotSim
    from hexotica.runtime import run_precise, run_virtual

    console = Console(stderr=True)
    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(bar_width=24),
        TextColumn("{task.completed:6.2f}/{task.total:g} s simulated"),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        console=console,
        transient=True,
        disable=not console.is_terminal,
    )
    sim = RobotSim(desc, cfg)
    with progress:
        task = progress.add_task(f"walk {cfg.gait}", total=cfg.seconds, info="starting")

        async def main() -> WalkResult:
            async with sigterm_cancels():
                return await sim.run(lambda s: _tick(s, progress, task),
                                     around=lambda robot: _around(robot, record, view))

        return run_precise(main()) if realtime else run_virtual(main())


def _tick(sim: RobotSim, progress: Progress, task: TaskID) -> None:
    robot = sim.robot
    if robot is None:
        return
    done = sim.elapsed
    info = f"steps {robot.steps}, cycles {robot.cycles}, {robot.calls} handler calls"
    progress.update(task, completed=min(done, sim.config.seconds), info=info)


def print_summary(result: WalkResult, console: object, *, realtime: bool = False) -> None:
    """The short summary table (on ``console``, a rich Console)."""
    from rich.console import Console
    from rich.table import Table

    assert isinstance(console, Console)
    s = result.summary()
    bus = result.bus
    table = Table(title=f"hexotica walk: {s['gait']}", show_header=False, title_justify="left")
    table.add_column("what", style="bold")
    table.add_column("value")
    speedup = result.sim_seconds / result.wall_seconds if result.wall_seconds > 0 else math.inf
    clock = "precise loop" if realtime else "virtual time"
    table.add_row("time", f"{result.sim_seconds:.2f} s simulated in {result.wall_seconds:.2f} s "
                          f"wall ({speedup:.1f}x real time, {clock})")
    table.add_row("gait", f"{s['steps']} steps (phases), {s['cycles']} full cycles, "
                          f"{s['handler_calls']} handler calls; stance "
                          f"{result.config.stance_speed:g} mm/s, alpha "
                          f"{math.degrees(result.config.alpha):+.1f} deg"
                          + (f", turn {result.config.turn:+.3f} rad/s" if result.config.turn
                             else ""))
    odo, feet = result.pose, result.plant_pose
    # lengths in m, angles in degrees: as the live page and the drive panel show them
    table.add_row("distance", f"{result.distance:.3f} m odometry (the stance strokes the "
                              f"master commanded, rigid body over the feet on the ground); "
                              f"{result.plant_distance():.3f} m from the simulated feet")
    table.add_row("pose", f"odometry x {odo.x:+.3f} m, y {odo.y:+.3f} m, heading "
                          f"{math.degrees(odo.heading):+.1f} deg; simulated feet x "
                          f"{feet.x:+.3f} m, y {feet.y:+.3f} m, heading "
                          f"{math.degrees(feet.heading):+.1f} deg (REP 103: x forward, y left)")
    body = s.get("physics")
    if isinstance(body, dict):  # the physical body (--physics): what the "feet" above are
        table.add_row("physics", f"{body['engine']}: body height {body['height_min_m'] * 100:.1f}"
                      f"..{body['height_max_m'] * 100:.1f} cm, roll <= {body['roll_max_deg']:.1f}"
                      f" deg, pitch <= {body['pitch_max_deg']:.1f} deg, stance slip mean "
                      + ("-" if body["slip_mean_m_s"] is None
                         else f"{body['slip_mean_m_s'] * 1000:.1f} mm/s")
                      + f", at least {body['feet_down_min']} feet down")
    margin = result.min_stability_margin
    table.add_row("stability", "never stood up" if math.isnan(margin) else
                  f"min static margin {margin:.3f} m"
                  + (" [red](negative: it would have fallen)" if margin < 0 else ""))
    table.add_row("bus", f"{bus.utilisation * 100:.1f}% utilised at {result.desc.baud} baud, "
                         f"{s['transactions']} transactions + {s['broadcasts']} broadcasts, "
                         f"round trip p50 {s['rtt_p50_ms']} ms p99 {s['rtt_p99_ms']} ms")
    table.add_row("faults", f"{s['retries']} retries, {s['timeouts']} timeouts, "
                            f"{s['unreachable']} unreachable, {s['naks']} NAKs, "
                            f"{bus.collisions} collisions ({bus.collided_bytes} bytes garbled); "
                            f"injected: {s['faults']}")
    errors = result.observation.errors
    if errors:
        text = "; ".join(f"{t:.2f} s {name}: {rec.severity.name} {rec.num}"
                         for t, name, rec in errors[:6])
        more = f" (+{len(errors) - 6} more)" if len(errors) > 6 else ""
        table.add_row("errors latched", f"[red]{len(errors)}: {text}{more}")
    else:
        table.add_row("errors latched", "none")
    if result.legs_lost:
        table.add_row("legs lost", "; ".join(f"{t:.2f} s {name}: {why}"
                                             for t, name, why in result.legs_lost)
                      + f"; walked on in {result.gait.name}")
    table.add_row("recoveries", f"{s['recoveries']} moves re-sent by chk_pos, "
                                f"{s['stop_errors_resumed']} STOP errors resumed, "
                                f"{s['warnings_heard']} warnings heard")
    failure = verdict(result)
    if failure is not None:
        table.add_row("result", f"[red]FAILED: {failure}")
    else:
        table.add_row("result", "walked")
    console.print(table)
