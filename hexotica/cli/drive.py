"""``hexotica drive``: steer the robot from the keyboard, with a status panel redrawn in place.

Theory of operation
-------------------
One asyncio loop, the precise loop in real time, runs the robot and this command together:

- the robot: :func:`hexotica.simulated_robot` (SimBus, three simulated slaves and the master on
  this loop; ``--seed``, ``--robot``, ``--faults``), or :meth:`hexotica.Robot.connect` with
  ``--port`` (slaves on a line, a pty or ``hexotica bus``);
- the keys: prompt_toolkit's terminal input attached to the loop (``add_reader`` on stdin, no
  thread), the terminal in raw mode while the command runs, so each key arrives as it is pressed
  and Ctrl-C arrives as a key, not a signal. A key goes through the table shared with the web
  view (:data:`hexotica.node.teleop.KEYS`, :class:`~hexotica.node.teleop.Teleop`) and the
  command it gives goes to the robot at once. ``--script`` plays a list of keys and waits
  instead of reading the keyboard (tests, demos, no terminal needed);
- the panel (:mod:`hexotica.cli.drive_panel`): ``robot.snapshot()`` rendered by rich ten times a
  second, redrawn in place.

Why these two libraries: prompt_toolkit decodes keys (arrows' escape sequences, a lone Esc,
Windows consoles) on the asyncio loop without blocking it, and puts the terminal back as it was
on every exit; rich, already a dependency, renders the tables and redraws them in place, and the
last panel stays in the scrollback after the command ends (prompt_toolkit's own renderer would
take the whole screen and repaints only the cells that changed; curses does not run on asyncio).

Endings: ``q`` (exit 0), Ctrl-C (the key, or SIGINT; exit 130), SIGTERM (exit 143),
``--seconds`` passed or the script played out (exit 0), a robot failure (one line, exit 1).
Every one leaves the robot's context first (:func:`~hexotica.cli.ending.brake_first`), which
brakes every leg (a broadcast STOP) and QUITs the slaves it started; only then are the live
view and the recording closed (each bounded), and "every leg braked" printed. A standard input
that is not a terminal is refused (exit 2) unless ``--script`` drives.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import enum
import sys
from collections.abc import Iterator
from contextlib import AbstractAsyncContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from hexotica.cli import UsageError
from hexotica.cli.ending import brake_first, sigterm_cancels
from hexotica.cli.options import add_physics_option, check_physics, integer, real
from hexotica.cli.recording import add_record_option, check_record, recording
from hexotica.cli.viewing import add_view_option, check_view, viewing
from hexotica.node.modes import PoseOverridden, RobotBusy, StopOverridden
from hexotica.node.teleop import KEYS, Action, Command, Teleop, within

if TYPE_CHECKING:
    from hexotica.cli.drive_panel import Screen
    from hexotica.control.body import Twist
    from hexotica.control.posing import BodyPose
    from hexotica.control.steer import Limits, Steering
    from hexotica.devices import BusFaults
    from hexotica.node.robot import Robot
    from hexotica.node.telemetry import Snapshot


#: panel redraws per second
REDRAW_HZ = 10.0
#: longest single wait of a --script (s)
MAX_WAIT = 3600.0
#: what Ctrl-C is called as a key (prompt_toolkit's name); stops like q, exits 130
CTRL_C = "c-c"
#: script words for keys whose name is awkward between commas
SCRIPT_ALIASES = {"space": " ", "ctrl-c": CTRL_C}


class Drivable(Protocol):
    """What the command uses of a :class:`hexotica.Robot`."""

    @property
    def now(self) -> float: ...
    @property
    def gait(self) -> str: ...
    @property
    def command(self) -> Twist: ...
    @property
    def limits(self) -> Limits: ...
    @property
    def steering(self) -> Steering: ...
    async def drive(self, vx: float, vy: float, wz: float) -> None: ...
    async def change_gait(self, name: str) -> None: ...
    async def stop(self) -> None: ...
    @property
    def body_pose(self) -> BodyPose | None: ...
    async def pose_body(self, x: float = 0.0, y: float = 0.0, z: float = 0.0,
                        yaw: float = 0.0) -> None: ...
    async def wait(self, *, seconds: float | None = None) -> None: ...
    def snapshot(self) -> Snapshot: ...


class Outcome(enum.Enum):
    """Why a drive ended."""

    QUIT = "quit"  # q, or the keyboard went away
    INTERRUPTED = "interrupted"  # Ctrl-C
    TIME = "time"  # --seconds passed
    SCRIPT_DONE = "script done"


@dataclass(frozen=True, slots=True)
class Wait:
    seconds: float


Step = str | Wait


def parse_script(text: str) -> list[Step]:
    """``"up,up,wait 2,a,space,q"`` -> key names and waits; ValueError naming a bad item."""
    steps: list[Step] = []
    for raw in text.split(","):
        item = raw.strip()
        word, _, rest = item.partition(" ")
        if word == "wait":
            try:
                steps.append(Wait(real(0, MAX_WAIT)(rest.strip())))
            except argparse.ArgumentTypeError as exc:
                raise ValueError(f"{item!r}: wait takes seconds: {exc}") from None
            continue
        key = SCRIPT_ALIASES.get(item, item)
        if key not in KEYS and key != CTRL_C:
            names = ", ".join(sorted(k for k in KEYS if k != " "))
            raise ValueError(f"{item!r} is not a key: expected 'wait S', space, ctrl-c, {names}")
        steps.append(key)
    return steps


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", metavar="URL",
                        help="slaves on a line: a serial port (/dev/ttyUSB0, /dev/pts/5) or "
                        "socket://HOST:PORT (hexotica bus); default: the simulated robot")
    parser.add_argument("--robot", type=Path, metavar="FILE",
                        help="robot description (default: the packaged one)")
    parser.add_argument("--seed", type=integer(), metavar="N",
                        help="simulation: seed of the pots' noise and the bus faults (default 0)")
    parser.add_argument("--faults", metavar="SPEC",
                        help="simulation: bus faults, e.g. ber=1e-5,drop=1e-4 (see hexotica bus)")
    parser.add_argument("--seconds", type=real(0, None, lo_open=True), metavar="S",
                        help="end after S seconds (default: when q is pressed)")
    parser.add_argument("--script", metavar="KEYS",
                        help="play keys instead of reading the keyboard, e.g. "
                        "'up,up,wait 2,a,wait 1,space,q' (key names as in the panel, space, "
                        "'wait S'); the drive ends when it has played")
    parser.add_argument("--margin", type=real(0, 1), metavar="S",
                        help="reply deadline allowance: USB/TCP latency on a line, the loop's "
                        "own lateness in the simulation (default 0.020 either way)")
    add_record_option(parser)
    add_view_option(parser)
    add_physics_option(parser)
    line = parser.add_argument_group("with --port")
    line.add_argument("--baud", type=integer(1), metavar="B", help="default: the description's")
    line.add_argument("--retries", type=integer(0), metavar="N",
                      help="retries before a slave is unreachable (default 3)")
    line.add_argument("--rs485", action="store_true", help="kernel RS-485 mode if supported")
    line.add_argument("--echo", action="store_true",
                      help="strip the local echo of a two-wire adapter")
    line.add_argument("--keep-slaves", action="store_true",
                      help="do not broadcast QUIT at the end (the legs are braked either way)")


def _check(args: argparse.Namespace) -> list[Step] | None:
    if args.port is None:
        for name in ("baud", "retries"):
            if getattr(args, name) is not None:
                raise UsageError(f"--{name} is for a line: give --port too")
        for name in ("rs485", "echo", "keep_slaves"):
            if getattr(args, name):
                raise UsageError(f"--{name.replace('_', '-')} is for a line: give --port too")
        _faults(args.faults)  # refused now, before anything starts
    else:
        for name in ("seed", "faults"):
            if getattr(args, name) is not None:
                raise UsageError(f"--{name} is for the simulation, not with --port")
    check_record(args)
    check_view(args)
    check_physics(args)
    if args.port is not None and args.physics is not None:
        raise UsageError("--physics is for the simulation, not with --port")
    script = None
    if args.script is not None:
        try:
            script = parse_script(args.script)
        except ValueError as exc:
            raise UsageError(f"--script: {exc}") from None
    elif not sys.stdin.isatty():
        raise UsageError("standard input is not a terminal: hexotica drive reads keys from "
                         "it; give --script KEYS to drive without one")
    return script


def open_robot(args: argparse.Namespace) -> AbstractAsyncContextManager[Robot]:
    """The robot the options name: simulated (default) or on ``--port``."""
    from hexotica.control import description
    from hexotica.node.robot import Robot
    from hexotica.node.simulated import simulated_robot

    desc = description.load(args.robot)
    if args.port is not None:
        return Robot.connect(
            args.port, desc, baud=args.baud, margin=args.margin, retries=args.retries,
            echo=args.echo, rs485=args.rs485, quit_on_close=not args.keep_slaves)
    # margin None: the simulated robot's own for the real clock (20 ms, not the 2 ms of
    # virtual time: the replies are as late as the loop, several ms on a busy machine)
    return simulated_robot(seed=args.seed or 0, robot=desc, faults=_faults(args.faults),
                           margin=args.margin, physics=args.physics)


def _faults(spec: str | None) -> BusFaults:
    from hexotica.devices import BusFaults

    try:
        return BusFaults.parse(spec or "")
    except ValueError as exc:
        raise UsageError(f"--faults: {exc}") from None


def run(args: argparse.Namespace) -> int:
    script = _check(args)
    from hexotica.runtime import run_precise

    outcome = run_precise(_main(args, script))
    if outcome is Outcome.INTERRUPTED:
        print("hexotica: interrupted", file=sys.stderr)
        return 130
    return 0


def _title(args: argparse.Namespace) -> str:
    where = f"on {args.port}" if args.port else f"simulated, seed {args.seed or 0}"
    return f"hexotica drive ({where})"


async def _main(args: argparse.Namespace, script: list[Step] | None) -> Outcome:
    async with sigterm_cancels():
        return await _drive_main(args, script)


async def _drive_main(args: argparse.Namespace, script: list[Step] | None) -> Outcome:
    from rich.console import Console

    from hexotica.cli.drive_panel import Screen, pose_text

    console = Console()
    robot_cm = open_robot(args)
    with Screen(console, _title(args)) as screen:
        # (the robot brakes as the drive ends, before the view and the recording close)
        async with (robot_cm as robot, recording(robot, args.record),
                    viewing(robot, args.view) as view, brake_first(robot)):
            if args.record is not None:
                screen.info.append(f"recording {args.record}")
            if view is not None:  # its keys steer the same robot (from its own command)
                screen.info.append(f"live view at {view.url}")
            outcome = await drive(robot, screen, script=script, seconds=args.seconds)
    last = screen.last
    assert last is not None  # drive() shows the robot as it ended
    ended = {Outcome.QUIT: "q", Outcome.INTERRUPTED: "Ctrl-C", Outcome.TIME: "--seconds",
             Outcome.SCRIPT_DONE: "end of --script"}[outcome]
    console.print(f"stopped ({ended}) after {last.t:.2f} s, every leg braked; odometry "
                  f"{pose_text(last.pose)}", markup=False, highlight=False, soft_wrap=True)
    if last.sim is not None:
        console.print(f"simulated feet {pose_text(last.sim.pose)}", markup=False,
                      highlight=False, soft_wrap=True)
    return outcome


async def drive(
    robot: Drivable, screen: Screen, *, script: list[Step] | None, seconds: float | None
) -> Outcome:
    """Steer ``robot`` from the keyboard (or ``script``) until q, Ctrl-C, ``seconds`` or the
    script's end; the panel on ``screen``. A robot failure propagates (as itself, not in an
    exception group).

    Keys are sent to the robot one at a time, in order (a stop returns when every foot is
    down, the keys pressed meanwhile wait); q and the end of a script take their turn like any
    key, Ctrl-C and ``seconds`` end the drive at once (leaving the robot's context brakes)."""
    keys: asyncio.Queue[str | None] = asyncio.Queue()  # typed or played; None: no more keys
    todo: asyncio.Queue[str] = asyncio.Queue()  # the keys for the robot, in order
    try:
        async with asyncio.TaskGroup() as tg:
            helpers = [tg.create_task(_redraw(robot, screen), name="drive panel"),
                       tg.create_task(_sender(robot, screen, todo), name="drive keys"),
                       tg.create_task(_watch(robot), name="drive watch")]
            with contextlib.ExitStack() as stack:
                if script is None:
                    stack.enter_context(_terminal_keys(keys))
                else:
                    helpers.append(tg.create_task(_play(script, keys), name="drive script"))
                outcome = await _steer(keys, todo, seconds)
            for task in helpers:  # they end with the drive
                task.cancel()
    except BaseExceptionGroup as group:  # one failure, as itself: the CLI prints one line
        raise group.exceptions[0] from None
    finally:  # the panel shows the robot as the drive ended, however it ended
        with contextlib.suppress(Exception):
            screen.show(robot.snapshot())
    return outcome


async def _steer(
    keys: asyncio.Queue[str | None], todo: asyncio.Queue[str], seconds: float | None
) -> Outcome:
    with contextlib.suppress(TimeoutError):
        async with asyncio.timeout(seconds):
            while True:
                name = await keys.get()
                if name == CTRL_C:
                    return Outcome.INTERRUPTED
                if name is None or KEYS.get(name) is Action.QUIT:
                    await todo.join()  # the keys before it first
                    return Outcome.QUIT if name is not None else Outcome.SCRIPT_DONE
                todo.put_nowait(name)
    return Outcome.TIME


async def _sender(robot: Drivable, screen: Screen, todo: asyncio.Queue[str]) -> None:
    while True:
        name = await todo.get()
        try:
            # from the robot's own command and gait: another operator (the web view) may have
            # steered it since the last key
            command = Teleop(twist=robot.command, gait=robot.gait,
                             pose=robot.body_pose).key(name)
            if command is None:
                continue
            command, limit = within(command, robot.command, robot.steering, robot.limits)
            # noted before it is sent: a stop takes until every foot is down
            screen.note(f"{robot.now:7.2f} s  {_label(name)}: {_describe(command)}"
                        + ("" if limit is None else f"  at the limit: {limit}"))
            try:
                await _send(robot, command)
            except ValueError as exc:  # a command the robot cannot follow: say so, go on
                screen.note(f"{robot.now:7.2f} s  {_label(name)}: refused: {exc}")
            except (StopOverridden, PoseOverridden) as exc:  # another operator (the page)
                screen.note(f"{robot.now:7.2f} s  {_label(name)}: {exc}")
            except RobotBusy as exc:  # a pose while walking, a walk while posing
                screen.note(f"{robot.now:7.2f} s  {_label(name)}: refused: {exc}")
        finally:
            todo.task_done()


async def _send(robot: Drivable, command: Command) -> None:
    if command.kind == "drive":
        t = command.twist
        await robot.drive(t.vx, t.vy, t.wz)
    elif command.kind == "gait":
        await robot.change_gait(command.gait)
    elif command.kind == "stop":
        await robot.stop()
    elif command.kind == "pose":
        p = command.pose
        await robot.pose_body(p.x, p.y, p.z, p.yaw)


async def _watch(robot: Drivable) -> None:
    """Raise the robot's failure when it fails (it stops itself; nobody else is waiting)."""
    while True:
        await robot.wait(seconds=3600.0)


def _label(name: str) -> str:
    return "space" if name == " " else name


def _describe(command: Command) -> str:
    from hexotica.cli.drive_panel import twist_text

    if command.kind == "drive":
        return "drive " + twist_text(command.twist)
    if command.kind == "gait":
        return f"gait {command.gait}"
    if command.kind == "pose":
        return f"pose {command.pose}"
    return command.kind


async def _redraw(robot: Drivable, screen: Screen) -> None:
    loop = asyncio.get_running_loop()
    period = 1.0 / REDRAW_HZ
    start = loop.time()
    tick = 0
    while True:
        screen.show(robot.snapshot())
        tick += 1
        await asyncio.sleep(max(0.0, start + tick * period - loop.time()))


async def _play(script: list[Step], keys: asyncio.Queue[str | None]) -> None:
    for step in script:
        if isinstance(step, Wait):
            await asyncio.sleep(step.seconds)
        else:
            keys.put_nowait(step)
    keys.put_nowait(None)


@contextlib.contextmanager
def _terminal_keys(keys: asyncio.Queue[str | None]) -> Iterator[None]:
    """Key names from the terminal on stdin into ``keys`` while inside (raw mode)."""
    from prompt_toolkit.input import create_input
    from prompt_toolkit.keys import Keys

    loop = asyncio.get_running_loop()
    term = create_input()
    flush: asyncio.TimerHandle | None = None

    def put(presses: list[object]) -> None:
        for press in presses:
            key = getattr(press, "key", None)
            keys.put_nowait(key.value if isinstance(key, Keys) else str(key))

    def flush_pending() -> None:  # a lone Esc, or half an escape sequence, after a pause
        put(list(term.flush_keys()))

    def readable() -> None:
        nonlocal flush
        put(list(term.read_keys()))
        if flush is not None:
            flush.cancel()
        flush = loop.call_later(0.05, flush_pending)
        if term.closed:
            keys.put_nowait("q")

    with term.raw_mode(), term.attach(readable):
        try:
            yield
        finally:
            if flush is not None:
                flush.cancel()

