"""``hexotica master``: walk the robot whose slaves run as separate processes on one line.

It opens ``--port`` (a device path, or ``socket://HOST:PORT`` for ``hexotica bus``), builds the
master's view of the six legs from the robot description (LEG_INFO.LIB over a
:class:`~hexotica.node.bus_master.BusMaster`), asks every leg for its status (a slave that does
not answer ends the run there, exit 1), sends the direction of travel, then drives a gait:
its handler is called by a fixed-rate task (``--rate``, 50 Hz by default) until ``--steps`` steps
are done or ``--seconds`` have passed. Then it broadcasts QUIT (unless ``--keep-slaves``) and
prints the transaction statistics; exit 0 (exit 1 when no step completed: the robot did not
walk).

- Ctrl-C: STOP_LEG is broadcast (the legs brake where they are), exit 130. The slaves keep
  serving.
- A leg fault (NAK, FATAL error, a slave that stops answering): STOP_LEG is broadcast, one line
  says what happened, exit 1. The slaves keep serving.

Gaits: anything with ``async def step(self) -> int`` (one handler call, returning the steps
completed so far; see :class:`Gait`): ``tripod`` (default) and ``ripple`` are
:mod:`hexotica.control.tripod` / :mod:`~hexotica.control.ripple` (their ``handler()`` is the
step, their ``steps`` the progress: :class:`HandlerGait`); ``exercise``
(:mod:`hexotica.control.exercise`) moves every leg through its via points together.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from hexotica.cli import UsageError
from hexotica.cli.options import (
    BAUD,
    MARGIN_S,
    RATE_HZ,
    RETRIES,
    add_loop_option,
    check_output,
    run_on_loop,
    write_output,
)

if TYPE_CHECKING:
    from hexotica.control.description import RobotDescription
    from hexotica.control.leg_info import RemoteLegs
    from hexotica.control.ripple import Ripple
    from hexotica.control.tripod import Tripod
    from hexotica.node.bus_master import BusMaster

HELP = "walk the robot: drive slaves in other processes over the bus (master controller)"

GAITS = ("tripod", "ripple", "exercise")
DEFAULT_STEPS = 8
DEFAULT_RATE = 50.0  # Hz, gait handler calls


class Gait(Protocol):
    """What the master's main loop drives."""

    async def step(self) -> int:
        """One handler call; the number of steps completed so far."""
        ...


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--port", required=True, metavar="URL",
        help="serial port path (/dev/ttyUSB0, /dev/pts/5) or pyserial URL (socket://HOST:PORT)",
    )
    parser.add_argument("--robot", type=Path, metavar="FILE",
                        help="robot description (default: packaged); must match the slaves'")
    parser.add_argument("--baud", type=int, metavar="B", help="default: the description's")
    parser.add_argument("--gait", choices=GAITS, default="tripod",
                        help="tripod (default), ripple, or exercise (every leg through its via "
                        "points together: a bring-up routine)")
    how_long = parser.add_mutually_exclusive_group()
    how_long.add_argument("--steps", type=int, metavar="N",
                          help=f"stop after N gait steps (default {DEFAULT_STEPS})")
    how_long.add_argument("--seconds", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument("--alpha", type=float, default=0.0, metavar="RAD",
                        help="direction of travel, rad, counter-clockwise from forward")
    parser.add_argument("--speed", type=int, metavar="MM_S",
                        help="stance foot speed, mm/s, 1..255 (default: the gait's, "
                        + ", ".join(f"{g} {default_speed(g)}" for g in GAITS) + ")")
    parser.add_argument("--rate", type=float, default=DEFAULT_RATE, metavar="HZ",
                        help=f"gait handler calls per second (default {DEFAULT_RATE:g})")
    parser.add_argument("--margin", type=float, metavar="S",
                        help="reply deadline allowance for USB/TCP latency (default 0.020)")
    parser.add_argument("--retries", type=int, default=3, metavar="N",
                        help="retries before a slave is unreachable (default 3)")
    parser.add_argument("--keep-slaves", action="store_true",
                        help="do not broadcast QUIT at the end")
    parser.add_argument("--json", type=Path, metavar="FILE",
                        help="write the run's transaction statistics as JSON")
    add_loop_option(parser)
    parser.add_argument("--rs485", action="store_true", help="kernel RS-485 mode if supported")
    parser.add_argument("--echo", action="store_true",
                        help="strip the local echo of a two-wire adapter")


def default_speed(gait: str) -> int:
    """The stance foot speed (mm/s) a gait walks at unless told: the gait module's own."""
    from hexotica.node.simulation import DEFAULT_SPEED

    # the exercise moves every leg like a tripod's stance
    return int(DEFAULT_SPEED.get(gait, DEFAULT_SPEED["tripod"]))


def _check(args: argparse.Namespace) -> None:
    check_output(args.json, "--json")
    if args.steps is not None and args.steps < 1:
        raise UsageError(f"--steps must be at least 1, got {args.steps}")
    # every float option must be finite: NaN fails every comparison and inf makes a deadline or
    # a period that never comes (--margin nan hung the first transaction forever)
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise UsageError(f"--seconds must be a finite number > 0, got {args.seconds}")
    if args.speed is None:
        args.speed = default_speed(args.gait)
    if not 1 <= args.speed <= 255:
        raise UsageError(f"--speed must be 1..255 mm/s, got {args.speed}")
    if not abs(args.alpha) <= 3.1416:
        raise UsageError(f"--alpha must be within -3.1416..3.1416 rad, got {args.alpha}")
    if not RATE_HZ.holds(args.rate):
        raise UsageError(f"--rate must be {RATE_HZ}, got {args.rate}")
    if args.baud is not None and not BAUD.holds(args.baud):
        raise UsageError(f"--baud must be {BAUD}, got {args.baud}")
    if args.margin is not None and not MARGIN_S.holds(args.margin):
        raise UsageError(f"--margin must be {MARGIN_S}, got {args.margin}")
    if not RETRIES.holds(args.retries):
        raise UsageError(f"--retries must be {RETRIES}, got {args.retries}")


class HandlerGait:
    """A TRIPOD.LIB/RIPPLE.LIB gait (its ``handler()`` and ``steps``) as a :class:`Gait`."""

    def __init__(self, gait: Tripod | Ripple) -> None:
        self.gait = gait
        self.name = gait.name

    async def step(self) -> int:
        await self.gait.handler()
        return self.gait.steps


def make_gait(
    name: str, legs: RemoteLegs, speed: int, desc: RobotDescription | None = None
) -> Gait:
    """The gait called ``name`` (``exercise``, ``tripod``, ``ripple``) over ``legs``.

    Tripod and ripple get the via points' path lengths from ``desc`` (their speed ratios).
    """
    from hexotica.control.gait import Paths

    if name == "exercise":
        from hexotica.control.exercise import Exercise

        return Exercise(legs, speed)
    paths = None if desc is None else Paths.of(desc.leg.via_points)
    if name == "tripod":
        from hexotica.control.tripod import Tripod

        return HandlerGait(Tripod(list(legs), float(speed), paths=paths))
    if name == "ripple":
        from hexotica.control.ripple import Ripple

        return HandlerGait(Ripple(list(legs), float(speed), paths=paths))
    raise UsageError(f"--gait {name!r}: expected one of {', '.join(GAITS)}")


@dataclass
class RunResult:
    steps: int
    seconds: float
    quit_sent: bool


async def drive(
    gait: Gait,
    *,
    rate: float,
    steps: int | None,
    seconds: float | None,
    on_step: Callable[[int, float], None] | None = None,
) -> tuple[int, float]:
    """Call ``gait.step()`` at ``rate`` Hz until ``steps`` are done or ``seconds`` passed.

    Returns (steps done, seconds taken) on the running loop's clock. ``seconds`` ends the run
    on time even between two calls (a running call finishes first). A gait's exception
    propagates.
    """
    from hexotica.runtime import FixedRateTask

    loop = asyncio.get_running_loop()
    t0 = loop.time()
    end = math.inf if seconds is None else t0 + seconds
    done = 0

    async def tick() -> None:
        nonlocal done
        done = await gait.step()
        if on_step is not None:
            on_step(done, loop.time() - t0)
        if (steps is not None and done >= steps) or loop.time() >= end:
            task.stop()

    task = FixedRateTask(tick, rate, name="gait handler")
    # The time limit is kept between handler calls too (a call every 20 s must not run 20 s).
    limit = None if seconds is None else loop.call_at(end, task.stop)
    try:
        await task.run()
    finally:
        if limit is not None:
            limit.cancel()
    return done, loop.time() - t0


async def run_robot(
    bus: BusMaster,
    desc: RobotDescription,
    *,
    gait: str = "tripod",
    speed: int | None = None,
    alpha: float = 0.0,
    steps: int | None = DEFAULT_STEPS,
    seconds: float | None = None,
    rate: float = DEFAULT_RATE,
    quit: bool = True,
    say: Callable[[str], None] = lambda text: None,
    on_step: Callable[[int, float], None] | None = None,
) -> RunResult:
    """Survey, direction, gait, QUIT: the whole of ``hexotica master`` on a running bus.

    On any exception (cancellation included) STOP_LEG is broadcast before it propagates.
    """
    from hexotica.control.leg_info import RemoteLegs, survey

    legs = RemoteLegs(bus, desc)
    walking = make_gait(gait, legs, default_speed(gait) if speed is None else speed, desc)
    await survey(legs)
    say(f"{len(legs.slaves)} slaves answer for {len(legs)} legs")
    try:
        if alpha:
            await legs.dirn(alpha)
        done, took = await drive(walking, rate=rate, steps=steps, seconds=seconds,
                                 on_step=on_step)
    except BaseException:
        # Ctrl-C, a leg fault, a dead slave: brake every leg (a broadcast needs no answer).
        await asyncio.shield(legs.stop_all())
        raise
    if quit:
        await legs.quit_all()
    return RunResult(done, took, quit)


def run(args: argparse.Namespace) -> int:
    _check(args)
    from hexotica.control import description

    desc = description.load(args.robot)
    return run_on_loop(args.loop, _main(args, desc))


async def _main(args: argparse.Namespace, desc: RobotDescription) -> int:
    from hexotica.devices import open_serial
    from hexotica.node.bus_master import DEFAULT_MARGIN, BusMaster

    baud = args.baud or desc.baud
    stream = open_serial(args.port, baud, rs485=args.rs485, echo=args.echo)
    margin = DEFAULT_MARGIN if args.margin is None else args.margin
    bus = BusMaster(stream, baud=baud, margin=margin, retries=args.retries,
                    turnaround=desc.turnaround_s(baud))
    err = sys.stderr
    how_long = (f"{args.seconds:g} s" if args.seconds is not None
                else f"{args.steps or DEFAULT_STEPS} steps")
    print(f"hexotica master: {args.gait} for {how_long} at {args.speed} mm/s, alpha "
          f"{args.alpha:g} rad, on {args.port} at {baud} baud", file=err, flush=True)
    try:
        async with bus:
            result = await _run_with_progress(args, bus, desc)
        print(f"hexotica master: {result.steps} steps in {result.seconds:.1f} s"
              + ("; QUIT sent" if result.quit_sent else "; slaves left running"))
        if result.steps == 0:  # nothing failed, yet the robot did not walk: not a success
            print(f"hexotica: no step completed in {result.seconds:.1f} s "
                  f"(--rate {args.rate:g} Hz)", file=err)
            return 1
    finally:
        _report(bus, args)
        await stream.close()
    return 0


async def _run_with_progress(args: argparse.Namespace, bus: BusMaster,
                             desc: RobotDescription) -> RunResult:
    steps = None if args.seconds is not None else (args.steps or DEFAULT_STEPS)

    def say(text: str) -> None:
        print(f"hexotica master: {text}; walking", file=sys.stderr, flush=True)

    async def go(on_step: Callable[[int, float], None] | None) -> RunResult:
        return await run_robot(
            bus, desc, gait=args.gait, speed=args.speed, alpha=args.alpha, steps=steps,
            seconds=args.seconds, rate=args.rate, quit=not args.keep_slaves, say=say,
            on_step=on_step,
        )

    if not sys.stderr.isatty():
        return await go(None)
    from rich.console import Console
    from rich.progress import Progress

    total = float(args.seconds) if args.seconds is not None else float(steps or 0)
    with Progress(console=Console(stderr=True), transient=True) as progress:
        bar = progress.add_task(args.gait, total=total)

        def on_step(done: int, took: float) -> None:
            st = bus.stats
            progress.update(bar, completed=took if args.seconds is not None else done,
                            description=f"{args.gait}: {done} steps, {st.requests} requests, "
                            f"{st.retries} retries")

        return await go(on_step)


def _report(bus: BusMaster, args: argparse.Namespace) -> None:
    st = bus.stats
    ms = [st.rtt(q) * 1e3 for q in (50, 99, 100)]
    print(f"transactions: {st.requests} requests, {st.replies} replies, {st.retries} retries, "
          f"{st.timeouts} timeouts, {st.unreachable} unreachable, {st.naks} NAKs, "
          f"{st.broadcasts} broadcasts")
    print(f"round trip: p50 {ms[0]:.2f} ms, p99 {ms[1]:.2f} ms, max {ms[2]:.2f} ms "
          f"(deadline {bus.reply_window(13) * 1e3:.2f} ms for a MOVE_LEG)")
    if args.json is not None:
        data = {"summary": st.summary(),
                "per_slave": {str(a): vars(c) for a, c in sorted(st.per_slave.items())}}
        write_output(args.json, json.dumps(data, indent=2) + "\n")
