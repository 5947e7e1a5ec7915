"""``hexotica master``: walk the robot whose slaves run as separate processes on one line.

A thin command over :class:`hexotica.Robot` (:meth:`~hexotica.Robot.connect`): it opens
``--port`` (a device path, or ``socket://HOST:PORT`` for ``hexotica bus``), asks every leg for
its status (a slave that does not answer ends the run there, exit 1), then walks the gait
(``--gait``, at ``--speed`` in direction ``--alpha``, turning at ``--turn``) until ``--steps``
steps are done or ``--seconds`` have passed. Then it broadcasts QUIT (unless ``--keep-slaves``)
and prints the walk's figures and the transaction statistics; exit 0 (exit 1 when no step
completed: the robot did not walk).

- Ctrl-C or SIGTERM: STOP_LEG is broadcast (the legs brake where they are), exit 130 for
  Ctrl-C, 143 for SIGTERM (:mod:`hexotica.cli.ending`). The slaves keep serving.
- However the run ends, the legs brake (and QUIT goes out) before the live view and the
  recording are closed, and the line that says so is printed after it has happened.
- Two slaves answering to one address (both replies heard: more replies than copies of a
  request, :mod:`hexotica.node.duplicates`): a warning when first seen, a count in the
  statistics (``duplicate replies: ...``, JSON ``duplicate_replies``); the run goes on.
- A leg fault (NAK, FATAL error, a slave that stops answering, a phase that times out):
  STOP_LEG is broadcast, one line says what happened, exit 1. The slaves keep serving.

Gaits: the registry's (:mod:`hexotica.control.gaits`): ``tripod`` (default), ``ripple``,
``wave``, and ``exercise`` (every leg through its via points together: bring-up).
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from hexotica.cli import UsageError
from hexotica.cli.ending import brake_first, sigterm_cancels
from hexotica.cli.options import (
    BAUD,
    MARGIN_S,
    RATE_HZ,
    RETRIES,
    add_loop_option,
    check_output,
    check_turn,
    real,
    run_on_loop,
    write_output,
)
from hexotica.cli.recording import add_record_option, check_record, recording
from hexotica.cli.viewing import add_view_option, check_view, viewing
from hexotica.proto import ALPHA_MAX, MAX_SPEED

if TYPE_CHECKING:
    from hexotica.control.description import RobotDescription
    from hexotica.node.duplicates import DuplicateWatch
    from hexotica.node.robot import Robot


GAITS = ("tripod", "ripple", "wave", "exercise")
DEFAULT_STEPS = 8
DEFAULT_RATE = 50.0  # Hz, gait handler calls
#: the largest --turn (rad/s): the outer feet would need more than the wire's 255 mm/s
MAX_TURN = 1.0


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--port", required=True, metavar="URL",
        help="serial port path (/dev/ttyUSB0, /dev/pts/5) or pyserial URL (socket://HOST:PORT)",
    )
    parser.add_argument("--robot", type=Path, metavar="FILE",
                        help="robot description (default: packaged); must match the slaves'")
    parser.add_argument("--baud", type=int, metavar="B", help="default: the description's")
    parser.add_argument("--gait", choices=GAITS, default="tripod",
                        help="tripod (default), ripple, wave, or exercise (every leg through its "
                        "via points together: a bring-up routine for a robot on a stand)")
    how_long = parser.add_mutually_exclusive_group()
    how_long.add_argument("--steps", type=int, metavar="N",
                          help=f"stop after N gait steps (default {DEFAULT_STEPS})")
    how_long.add_argument("--seconds", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument("--alpha", type=float, default=0.0, metavar="RAD",
                        help="direction of travel, rad, counter-clockwise from forward")
    parser.add_argument("--turn", type=float, default=0.0, metavar="RAD_S",
                        help="turn while walking, rad/s counter-clockwise (alone: in place)")
    parser.add_argument("--speed", type=int, metavar="MM_S",
                        help="stance foot speed, mm/s, 1..255 (default: the gait's, "
                        + ", ".join(f"{g} {default_speed(g)}" for g in GAITS) + ")")
    parser.add_argument("--rate", type=float, default=DEFAULT_RATE, metavar="HZ",
                        help=f"gait handler calls per second (default {DEFAULT_RATE:g})")
    parser.add_argument("--margin", type=float, metavar="S",
                        help="reply deadline allowance for USB/TCP latency (default 0.020)")
    parser.add_argument("--retries", type=int, default=3, metavar="N",
                        help="retries at least before a slave is unreachable (default 3)")
    parser.add_argument("--give-up", type=real(0.0, 60.0), metavar="S",
                        help="seconds a slave may stay silent before it is given up (default: "
                        "the robot description's bus.give_up, 0.5; 0: after one request's "
                        "1 + retries attempts)")
    parser.add_argument("--keep-slaves", action="store_true",
                        help="do not broadcast QUIT at the end")
    parser.add_argument("--json", type=Path, metavar="FILE",
                        help="write the walk's summary and transaction statistics as JSON")
    add_loop_option(parser)
    parser.add_argument("--rs485", action="store_true", help="kernel RS-485 mode if supported")
    parser.add_argument("--echo", action="store_true",
                        help="strip the local echo of a two-wire adapter")
    add_record_option(parser)
    add_view_option(parser)


def default_speed(gait: str) -> int:
    """The stance foot speed (mm/s) a gait walks at unless told: the gait registry's."""
    from hexotica.control.gaits import GAITS as REGISTRY

    return int(REGISTRY[gait].default_speed)


def _check(args: argparse.Namespace) -> None:
    check_output(args.json, "--json")
    check_record(args)
    if args.steps is not None and args.steps < 1:
        raise UsageError(f"--steps must be at least 1, got {args.steps}")
    # every float option must be finite: NaN fails every comparison and inf makes a deadline or
    # a period that never comes (--margin nan hung the first transaction forever)
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise UsageError(f"--seconds must be a finite number > 0, got {args.seconds}")
    if args.speed is None:
        args.speed = default_speed(args.gait)
    if not 1 <= args.speed <= MAX_SPEED:
        raise UsageError(f"--speed must be 1..{MAX_SPEED} mm/s, got {args.speed}")
    if not (math.isfinite(args.turn) and abs(args.turn) <= MAX_TURN):
        raise UsageError(f"--turn must be within -{MAX_TURN:g}..{MAX_TURN:g} rad/s, "
                         f"got {args.turn}")
    if args.turn and args.gait == "exercise":
        raise UsageError("--turn needs a walking gait; the exercise does not walk")
    if not abs(args.alpha) <= ALPHA_MAX:
        raise UsageError(f"--alpha must be within -{ALPHA_MAX}..{ALPHA_MAX} rad, got {args.alpha}")
    if not RATE_HZ.holds(args.rate):
        raise UsageError(f"--rate must be {RATE_HZ}, got {args.rate}")
    if args.baud is not None and not BAUD.holds(args.baud):
        raise UsageError(f"--baud must be {BAUD}, got {args.baud}")
    if args.margin is not None and not MARGIN_S.holds(args.margin):
        raise UsageError(f"--margin must be {MARGIN_S}, got {args.margin}")
    if not RETRIES.holds(args.retries):
        raise UsageError(f"--retries must be {RETRIES}, got {args.retries}")
    check_view(args)


def run(args: argparse.Namespace) -> int:
    _check(args)
    from hexotica.control import description

    desc = description.load(args.robot)
    check_turn(desc, args.gait, args.speed, args.alpha, args.turn)  # drive()'s envelope
    return run_on_loop(args.loop, _main(args, desc))


async def _main(args: argparse.Namespace, desc: RobotDescription) -> int:
    async with sigterm_cancels():  # SIGTERM: braked as for Ctrl-C, then exit 143
        return await _run_master(args, desc)


async def _run_master(args: argparse.Namespace, desc: RobotDescription) -> int:
    from hexotica.node.robot import Robot

    baud = args.baud or desc.baud
    steps = None if args.seconds is not None else (args.steps or DEFAULT_STEPS)
    how_long = f"{args.seconds:g} s" if args.seconds is not None else f"{steps} steps"
    print(f"hexotica master: {args.gait} for {how_long} at {args.speed} mm/s, alpha "
          f"{math.degrees(args.alpha):+.1f} deg, turn {args.turn:g} rad/s, on {args.port} "
          f"at {baud} baud",
          file=sys.stderr, flush=True)
    from hexotica.devices import open_serial
    from hexotica.node.bus_master import BusPolicy
    from hexotica.node.duplicates import DuplicateWatch

    def twice(addr: int) -> None:
        print(f"hexotica master: warning: address {addr} answered one request twice: two slaves "
              "on the line have that address? (both execute every command to it)",
              file=sys.stderr, flush=True)

    stream = open_serial(args.port, baud, rs485=args.rs485, echo=args.echo)
    watch = DuplicateWatch(stream, on_duplicate=twice)
    policy = BusPolicy.from_description(desc, baud=baud, margin=args.margin,
                                        retries=args.retries, give_up=args.give_up)
    master = policy.master(watch)
    robot = Robot(master, desc, rate=args.rate, quit_on_close=not args.keep_slaves)
    try:
        async with robot, recording(robot, args.record), viewing(robot, args.view):
            async with brake_first(robot):  # braked (and QUIT sent) before the view closes
                print(f"hexotica master: {len(robot.remote.slaves)} slaves answer for "
                      f"{len(robot.remote)} legs; walking", file=sys.stderr, flush=True)
                await _walk(robot, args, steps)
                steps_done, took = robot.steps, robot.now
            print(f"hexotica master: {steps_done} steps in {took:.1f} s"
                  + ("; slaves left running" if args.keep_slaves else "; QUIT sent"),
                  flush=True)
        if steps_done == 0:  # nothing failed, yet the robot did not walk: not a success
            print(f"hexotica: no step completed in {took:.1f} s (--rate {args.rate:g} Hz)",
                  file=sys.stderr)
            return 1
    finally:
        _report(robot, args, watch)
        await stream.close()
    return 0


async def _walk(robot: Robot, args: argparse.Namespace, steps: int | None) -> None:
    if args.turn:
        v = args.speed / 1000.0
        await robot.change_gait(args.gait)
        await robot.drive(v * math.cos(args.alpha), v * math.sin(args.alpha), args.turn)
    else:
        await robot.walk(args.gait, speed=args.speed, alpha=args.alpha)
    if not sys.stderr.isatty():
        await robot.wait(steps=steps, seconds=args.seconds)
        return
    from rich.console import Console
    from rich.progress import Progress

    total = float(args.seconds) if args.seconds is not None else float(steps or 0)
    with Progress(console=Console(stderr=True), transient=True) as progress:
        bar = progress.add_task(args.gait, total=total)
        waiting = asyncio.ensure_future(robot.wait(steps=steps, seconds=args.seconds))
        while not waiting.done():
            await asyncio.wait([waiting], timeout=0.1)
            st = robot.master_stats
            progress.update(bar, completed=robot.now if args.seconds is not None
                            else robot.steps,
                            description=f"{args.gait}: {robot.steps} steps, {st.requests} "
                            f"requests, {st.retries} retries")
        waiting.result()


def _report(robot: Robot, args: argparse.Namespace, watch: DuplicateWatch | None = None) -> None:
    st = robot.master_stats
    ms = [st.rtt(q) * 1e3 for q in (50, 99, 100)]
    from hexotica.control.odometry import path_length

    track = robot.odometer.track(asyncio.get_running_loop().time())
    pose, distance = track[-1], path_length(track)
    print(f"walk: {robot.steps} steps, {robot.cycles} cycles, {distance:.3f} m "
          f"odometry, displacement ({pose[1]:+.3f}, {pose[2]:+.3f}) m, heading "
          f"{math.degrees(pose[3]):+.1f} deg")
    print(f"transactions: {st.requests} requests, {st.replies} replies, {st.retries} retries, "
          f"{st.timeouts} timeouts, {st.unreachable} unreachable, {st.naks} NAKs, "
          f"{st.broadcasts} broadcasts")
    print(f"round trip: p50 {ms[0]:.2f} ms, p99 {ms[1]:.2f} ms, max {ms[2]:.2f} ms "
          f"(deadline {robot.master.reply_window(13) * 1e3:.2f} ms for a MOVE_LEG)")
    twice = {} if watch is None else dict(sorted(watch.duplicates.items()))
    if twice:
        print("duplicate replies: " + ", ".join(f"address {a} answered {n} requests twice"
                                                for a, n in twice.items()))
    if args.json is not None:
        data = {
            "gait": robot.gait, "steps": robot.steps, "cycles": robot.cycles,
            "seconds": round(robot.now, 6), "distance_m": round(distance, 6),
            "displacement_m": [round(pose[1], 6), round(pose[2], 6)],
            "heading_deg": round(math.degrees(pose[3]), 4),
            "failure": None if robot.failure is None else str(robot.failure),
            "summary": st.summary(),
            "duplicate_replies": {str(a): n for a, n in twice.items()},
            "per_slave": {str(a): dataclasses.asdict(c) for a, c in sorted(st.per_slave.items())},
        }
        write_output(args.json, json.dumps(data, indent=2) + "\n")
