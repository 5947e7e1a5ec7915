"""The robot as one object: ``hexotica.Robot``, to embed, steer while it walks, and trust.

Theory of operation
-------------------
A :class:`Robot` is the master controller of the seed, on the running event loop: a
:class:`~hexotica.node.bus_master.BusMaster` on a byte stream, the six
:class:`~hexotica.control.leg_info.LegInfo` proxies, and a gait from the registry
(:mod:`hexotica.control.gaits`) stepped by a :class:`~hexotica.runtime.FixedRateTask` at the
gait rate (50 Hz). The Robot is a facade over a few parts, each of which gets what it needs as
arguments and callbacks, never the Robot:

- the gait driver (:mod:`hexotica.node.driver`): the modes (:mod:`hexotica.node.modes`: one
  table of mode x call), drains, gait replacement, lost legs;
- the reporting (:mod:`hexotica.node.reporting`): snapshots, each leg, the bus figures;
- the feeds (:mod:`hexotica.node.feeds`): a bounded queue per consumer of snapshots and of
  bus transactions;
- the odometry (:class:`~hexotica.control.odometry.Odometer`), fed by the gait log.

Every command returns at once and takes effect at the next tick, except :meth:`Robot.stop`,
which returns once the robot stands. :meth:`Robot.walk` and :meth:`Robot.drive` set the
command (a body velocity ``(vx, vy, wz)``, REP 103, becomes each leg's direction and stance
speed by :func:`~hexotica.control.body.leg_commands`); :meth:`Robot.change_gait` drains the
gait and hands the legs to the new one; :meth:`Robot.stop` drains, then broadcasts STOP_LEG;
:meth:`Robot.pose_body` moves the standing body over its feet (:mod:`hexotica.control.posing`)
and returns once it is there.
In every mode each call acts, is a no-op, or raises at once (docs/robot.md has the table).

A tick that raises (a phase that timed out, a leg fault, a slave given up) fails the robot:
STOP_LEG is broadcast at once, :meth:`Robot.wait` and every later command raise
:class:`RobotFailed`, and :attr:`Robot.failure` keeps the first error. Leaving the ``async
with`` block brakes every leg (the bus master's emergency stop: STOP_LEG broadcast five times,
as nothing acknowledges it) on any exit, exception or cancellation included, then QUITs the
slaves if the robot started them (:func:`~hexotica.node.simulated.simulated_robot`) or was told
to; every later call raises :class:`RobotClosed`.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

from hexotica.control import description
from hexotica.control.body import Pose, Twist, wrap
from hexotica.control.description import RobotDescription
from hexotica.control.gait import GaitBase
from hexotica.control.gaits import WALKING_GAITS, gait_spec
from hexotica.control.leg_info import LegFault, RemoteLegs, survey
from hexotica.control.odometry import Odometer
from hexotica.control.posing import BodyPose, PoseLimits
from hexotica.control.steer import Limits, Steering
from hexotica.errors import HexoticaError
from hexotica.node import arguments as check
from hexotica.node.bus_master import BusMaster, BusPolicy, MasterStats
from hexotica.node.driver import MIN_MARGIN, GaitDriver
from hexotica.node.feeds import Feed
from hexotica.node.modes import (
    Mode,
    PoseOverridden,
    RobotBusy,
    RobotClosed,
    RobotFailed,
    StopOverridden,
)
from hexotica.node.reporting import Reporter
from hexotica.node.telemetry import BusFigures, LegSnapshot, SimTruth, Snapshot, Transaction
from hexotica.proto import MAX_SPEED, ErrorRecord, Severity
from hexotica.runtime import FixedRateTask

if TYPE_CHECKING:
    from hexotica.node.simulation import Simulation

#: gait handler calls per second
DEFAULT_RATE = 50.0
#: how long closing waits for the gait step under way before cancelling it (s)
STEP_GRACE = 2.0


class Robot:
    """The robot (see the module docstring). Build it with
    :func:`~hexotica.node.simulated.simulated_robot` or :meth:`connect`, or over your own
    :class:`BusMaster` and use it as ``async with``. ``sim`` is a simulation's ground truth
    (None on a real line); ``truth`` the callback a snapshot takes it from."""

    def __init__(
        self,
        master: BusMaster,
        desc: RobotDescription,
        *,
        rate: float = DEFAULT_RATE,
        quit_on_close: bool = False,
        sim: Simulation | None = None,
        truth: Callable[[], SimTruth] | None = None,
        gait: str = "tripod",
    ) -> None:
        self.master = master
        self.desc = desc
        self.sim = sim
        self.quit_on_close = quit_on_close
        self.rate = rate
        self.t0 = 0.0
        self._telemetry: Feed[Snapshot] = Feed()
        self._transactions: Feed[Transaction] = Feed()
        self._transaction_readers = 0  # while any, the master reports to the feed
        self._unlisten: Callable[[], None] = lambda: None
        self.remote = RemoteLegs(master, desc)
        self.driver = GaitDriver(self.remote, desc, gait=gait, brake=self._brake_now,
                                 now=lambda: self.now, rate=rate)
        d = self.driver
        self.ids, self.names, self.centres = d.ids, d.names, d.centres
        self.paths, self.stroke = d.paths, d.stroke
        self.odometer = Odometer(self.stroke, self.centres)
        d.gait.log.listeners.append(self.odometer.feed)
        self._task = FixedRateTask(self._tick, rate, name="robot gait")
        self._ticking: asyncio.Task[None] | None = None
        self._tick_event = asyncio.Event()
        self.reporter = Reporter(desc, d, master=lambda: self.master.stats,
                                 task=lambda: self._task.stats, odometry=lambda: self.odometry,
                                 now=lambda: self.now,
                                 truth=truth)
        self.hips = self.reporter.hips
        self._open = False
        self._closing = False
        self._failing: list[asyncio.Task[None]] = []

    @classmethod
    @asynccontextmanager
    async def connect(
        cls,
        port: str,
        robot: RobotDescription | str | Path | None = None,
        *,
        baud: int | None = None,
        margin: float | None = None,
        retries: int | None = None,
        give_up: float | None = None,
        echo: bool = False,
        rs485: bool = False,
        quit_on_close: bool = True,
        rate: float = DEFAULT_RATE,
    ) -> AsyncIterator[Robot]:
        """The robot whose slaves are on ``port`` (a device path or a pyserial URL, e.g.
        ``socket://127.0.0.1:4850`` for ``hexotica bus``), per the robot description
        ``robot`` (default: the packaged one). Every leg is asked for its status first; a
        slave that does not answer raises :class:`~hexotica.control.leg_info.LegFault`."""
        from hexotica.devices import open_serial

        desc = _description(robot)
        rate_baud = baud or desc.baud
        policy = BusPolicy.from_description(desc, baud=rate_baud, margin=margin,
                                            retries=retries, give_up=give_up)
        stream = open_serial(port, rate_baud, rs485=rs485, echo=echo)
        try:
            master = policy.master(stream)
            async with cls(master, desc, rate=rate, quit_on_close=quit_on_close) as bot:
                yield bot
        finally:
            await stream.close()

    async def __aenter__(self) -> Robot:
        if self._open or self._closing or self.driver.mode is Mode.CLOSED:
            raise RobotClosed("a Robot is entered once")
        loop = asyncio.get_running_loop()
        self.t0 = loop.time()
        self.master.start()
        self._open = True
        try:
            await survey(self.remote)
            await self.remote.dirn(0.0)  # the gaits assume every leg starts at alpha 0
        except BaseException:
            await self._close(quit=False)
            raise
        self._ticking = self._task.start()
        self._ticking.add_done_callback(self._tick_task_done)
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # after a failure or a cancellation the slaves are left serving (braked), unless they
        # are ours (a simulation)
        await self._close(quit=self.quit_on_close and (exc_type is None or self.sim is not None))

    async def _close(self, *, quit: bool = False) -> None:
        if not self._open:
            return
        self._open = False
        self._closing = True
        self.driver.close("the robot is closed: its async with block has exited")
        self._tick_event.set()
        await self._stop_ticking()
        if self._failing:
            await asyncio.wait(self._failing, timeout=self.master.emergency_stop_bound() + 1.0)
        try:
            # shielded: a cancelled application must still brake its robot
            await asyncio.shield(self._brake(quit=quit))
        finally:
            self._telemetry.close()
            self._transactions.close()
            await self.master.close()

    async def _stop_ticking(self) -> None:
        """Stop the gait task after the step under way (a transaction is never cut short: its
        reply would be left on the line); a step that does not end in ``STEP_GRACE`` seconds
        is cancelled."""
        self._task.stop()
        ticking = self._ticking
        if ticking is None or ticking.done():
            return
        if ticking is not asyncio.current_task():
            await asyncio.wait([ticking], timeout=STEP_GRACE)
            ticking.cancel()
            with contextlib.suppress(BaseException):
                await ticking

    async def _brake(self, *, quit: bool) -> None:
        """Brake every leg at once: the bus master's emergency stop (STOP_LEG broadcast
        several times, as nothing acknowledges it, in a time bounded whatever the margin),
        then QUIT if asked."""
        with contextlib.suppress(HexoticaError, OSError):
            await self.master.emergency_stop()  # each copy is reported by the master
            if quit:
                await self.remote.quit_all()

    async def _brake_now(self) -> None:
        # shielded: a failure must brake even if the task that noticed it is cancelled
        await asyncio.shield(self._brake(quit=False))

    # -- commands ------------------------------------------------------------------------------

    async def walk(self, gait: str = "tripod", *, speed: float | None = None,
                   alpha: float = 0.0) -> None:
        """Walk ``gait`` at stance speed ``speed`` mm/s (default: the gait's) in direction
        ``alpha`` (rad, counter-clockwise from forward): the seed's terms. Starts walking, or
        re-targets the walk (changing gaits as :meth:`change_gait` does); overrides a stop
        under way (:class:`StopOverridden` in its waiters). Returns at once. Arguments as
        :mod:`hexotica.node.arguments` says (TypeError, ValueError)."""
        self._check_alive()
        check.text("walk", "gait", gait)
        speed = None if speed is None else check.number("walk", "speed", speed)
        alpha = check.number("walk", "alpha", alpha)
        spec = gait_spec(gait)
        mm_s = spec.default_speed if speed is None else speed
        if not (math.isfinite(mm_s) and 1 <= mm_s <= MAX_SPEED):
            raise ValueError(f"speed must be 1..{MAX_SPEED} mm/s, got {speed}")
        if not (math.isfinite(alpha) and abs(alpha) <= math.pi + 1e-4):
            raise ValueError(f"alpha must be a finite angle in -pi..pi rad, got {alpha}")
        v = mm_s / 1000.0
        self.driver.walk(Twist(v * math.cos(alpha), v * math.sin(alpha), 0.0), gait)

    async def drive(self, vx: float, vy: float, wz: float) -> None:
        """Walk with body velocity ``vx`` forward, ``vy`` left (m/s), ``wz`` counter-clockwise
        (rad/s), in the selected gait; all zero is :meth:`stop` (and waits as it does).
        Otherwise returns at once; the steering re-aims every foot at the next tick.
        ValueError outside :attr:`limits` (naming the limit); numbers as
        :mod:`hexotica.node.arguments` says."""
        self._check_alive()
        twist = Twist(check.number("drive", "vx", vx), check.number("drive", "vy", vy),
                      check.number("drive", "wz", wz))
        if twist.is_zero:
            await self.stop()
            return
        self.driver.walk(twist, self.driver.selected, envelope=True)

    async def change_gait(self, name: str) -> None:
        """Walk in gait ``name`` from the next moment every foot is on the ground; the robot
        does not stop. Standing (or stopping), the next :meth:`walk` or :meth:`drive` uses it.
        Returns at once."""
        self._check_alive()
        check.text("change_gait", "name", name)
        self.driver.change_gait(name)

    async def stop(self) -> None:
        """Bring every foot to the ground, then stop every leg (STOP_LEG broadcast); returns
        when the robot stands (at once if it does). Any number of tasks may await it. Raises
        :class:`StopOverridden` if a walk overrides it first, :class:`RobotFailed` if the robot
        fails meanwhile, :class:`RobotClosed` if it closes."""
        await self.driver.stop()

    async def pose_body(self, x: float = 0.0, y: float = 0.0, z: float = 0.0, yaw: float = 0.0,
                        *, roll: float = 0.0, pitch: float = 0.0) -> None:
        """Move the standing body over its feet to ``x`` forward, ``y`` left (m), ``yaw``
        counter-clockwise (rad) relative to the nominal stance (every foot at its stroke
        centre; REP 103), every foot on the ground moved together
        (:mod:`hexotica.control.posing`: DIRN, MOVE_LEG, STOP_LEG). The first pose after a walk
        steps the feet, a tripod at a time, to their lift-off points first. Returns once the
        body is there, every foot down, within :attr:`pose_bound` seconds (or the robot fails:
        :class:`RobotFailed`).

        ValueError naming the bound outside :attr:`pose_limits`; ``z``, ``roll`` and ``pitch``
        other than 0 are refused (ValueError: the via points cannot raise, lower or tilt the
        body). :class:`RobotBusy` unless the robot stands or poses; a later pose re-aims it
        (this call then raises :class:`PoseOverridden`), as does :meth:`stop` (the body stays
        where it got to). A walk after a pose re-adopts the feet (as a gait change does)."""
        self._check_alive()
        args = [check.number("pose_body", name, v) for name, v in (
            ("x", x), ("y", y), ("z", z), ("yaw", yaw), ("roll", roll), ("pitch", pitch))]
        await self.driver.pose(BodyPose(args[0], args[1], args[2], args[3]), args[4], args[5])

    async def disable_leg(self, name: str) -> None:
        """Take leg ``name`` (e.g. ``"MID LEFT"``) out of service: once every other foot is
        down it is lifted clear (where its joints still allow it), and the wave walks on over
        the others in the order that keeps the body statically stable; standing, it is lifted
        at the next tick. Returns at once. ValueError if no such leg; :class:`RobotFailed` if no
        stable gait is left without it: the robot fails standing, and this returns once every
        other foot is down and braked (at most
        :data:`~hexotica.node.driver.FAIL_DRAIN_S` later)."""
        self._check_alive()
        check.text("disable_leg", "name", name)
        if name not in self.names:
            raise ValueError(f"no leg {name!r}; one of {', '.join(self.names)}")
        await self.driver.take_out([self.names.index(name)], "taken out of service")
        await self.driver.until_failed()

    async def halt(self) -> None:
        """Stop driving the gait at once, without bringing the feet down first, and brake
        every leg (STOP_LEG to each): the end of a batch walk, whose last instant is then
        what it was. Every later command raises :class:`RobotClosed`."""
        self.driver.close("the robot was halted")
        self._tick_event.set()
        await self._stop_ticking()
        await self.remote.stop_all()

    async def wait(self, *, steps: int | None = None, seconds: float | None = None) -> None:
        """Return after ``steps`` more gait steps (phases) or ``seconds`` of loop time,
        whichever comes first (at least one of them); a wait for steps also returns when the
        robot stands (no step will come). Raises :class:`RobotFailed` (its ``__cause__`` the
        error) if the robot fails meanwhile, or has already; :class:`RobotClosed` if it
        closes. ``steps`` a whole number >= 0, ``seconds`` a finite number >= 0
        (:mod:`hexotica.node.arguments`)."""
        self._check_alive()
        if steps is None and seconds is None:
            raise ValueError("wait for steps=, seconds= or both")
        steps = None if steps is None else check.count("wait", "steps", steps)
        seconds = None if seconds is None else check.number("wait", "seconds", seconds,
                                                            least=0.0)
        loop = asyncio.get_running_loop()
        target = None if steps is None else self.steps + steps
        deadline = math.inf if seconds is None else loop.time() + seconds
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout_at(deadline if math.isfinite(deadline) else None):
                while True:
                    self._check_alive()
                    if target is not None and (self.steps >= target
                                               or self.driver.mode is Mode.STANDING):
                        return
                    await self._tick_event.wait()
        self._check_alive()

    # -- state ---------------------------------------------------------------------------------

    @property
    def now(self) -> float:
        """Seconds since the robot started, on its loop's clock."""
        return asyncio.get_running_loop().time() - self.t0

    @property
    def mode(self) -> Mode:
        """What the robot is doing (:class:`~hexotica.node.modes.Mode`)."""
        return self.driver.mode

    @property
    def gait(self) -> str:
        """The gait walking now (during a change, the old one until the new takes over)."""
        return self.driver.gait.name

    @property
    def selected_gait(self) -> str:
        """The gait the robot walks, or will once a change under way is done."""
        return self.driver.selected

    @property
    def limits(self) -> Limits:
        """The envelope :meth:`drive` accepts in the gait walking now, or the one it is changing
        to (fastest vx, vy, wz and the combined foot-speed rule;
        :class:`~hexotica.control.steer.Limits`); outside it :meth:`drive` raises ValueError
        naming the limit."""
        return self.driver.limits

    @property
    def pose_limits(self) -> PoseLimits:
        """The envelope :meth:`pose_body` accepts (:class:`~hexotica.control.posing.PoseLimits`:
        x, y, yaw alone and every foot's reach; z, roll, pitch 0: refused)."""
        return self.driver.pose_limits

    @property
    def pose_bound(self) -> float:
        """The longest :meth:`pose_body` takes before the robot fails (s)."""
        return self.driver.posing.bound

    @property
    def body_pose(self) -> BodyPose | None:
        """Where the body stands over the nominal stance while a pose holds (posing, or
        standing after :meth:`pose_body`), else None (walking, or never posed)."""
        return self.driver.body_pose()

    @property
    def steering(self) -> Steering:
        """The steering (:mod:`hexotica.control.steer`): its counters, the twist in force."""
        return self.driver.steering

    @property
    def gait_object(self) -> GaitBase:
        return self.driver.gait

    @property
    def command(self) -> Twist:
        return self.driver.command

    @property
    def walking(self) -> bool:
        """Walking, or bringing the feet down to stop or to change gaits."""
        return self.driver.moving

    @property
    def steps(self) -> int:
        """Gait steps (phases) completed, over every gait walked."""
        return self.driver.steps

    @property
    def cycles(self) -> int:
        """Full gait cycles completed, over every gait walked."""
        return self.driver.cycles

    @property
    def calls(self) -> int:
        """Gait handler calls, over every gait walked."""
        return self.driver.calls

    @property
    def failure(self) -> HexoticaError | None:
        """What failed the robot (the first error: a StepTimeout, a LegFault...), or None."""
        return self.driver.modes.failure

    @property
    def failure_text(self) -> str:
        """Why the robot failed, in words ("" if it has not)."""
        return self.driver.modes.failure_text

    @property
    def legs_lost(self) -> list[tuple[float, str, str]]:
        """Legs taken out of service: (time since start, leg name, why)."""
        return self.driver.legs_lost

    @property
    def odometry(self) -> Pose:
        """Where the commanded stance strokes have carried the body (start frame, REP 103)."""
        _, x, y, h = self.odometer.pose_at(asyncio.get_running_loop().time())
        return Pose(x, y, wrap(h))

    @property
    def legs(self) -> tuple[LegSnapshot, ...]:
        """Each leg's last command, report and error, as the master knows them."""
        return self.reporter.legs()

    @property
    def stats(self) -> BusFigures:
        """The bus master's counters (:meth:`~hexotica.node.reporting.Reporter.bus`)."""
        return self.reporter.bus()

    @property
    def master_stats(self) -> MasterStats:
        """The bus master's own statistics (per slave, round trips...)."""
        return self.master.stats

    def snapshot(self) -> Snapshot:
        """The robot now."""
        return self.reporter.snapshot()

    async def telemetry(self) -> AsyncIterator[Snapshot]:
        """A snapshot per gait tick, until the robot closes (see the module docstring)."""
        async for snap in self._telemetry.items():
            yield snap

    async def transactions(self) -> AsyncIterator[Transaction]:
        """Every bus transaction the legs make, until the robot closes (``t`` in seconds
        since the robot started): the master's own reports, heard while anyone reads."""
        if self._transaction_readers == 0:
            self._unlisten = self.master.add_listener(self._on_transaction)
        self._transaction_readers += 1
        try:
            async for tr in self._transactions.items():
                yield tr
        finally:
            self._transaction_readers -= 1
            if self._transaction_readers == 0:
                self._unlisten()

    def _on_transaction(self, tr: Transaction) -> None:
        if self._transactions:
            self._transactions.put(dataclasses.replace(tr, t=tr.t - self.t0))

    def track(self, end: float) -> list[tuple[float, float, float, float]]:
        """The odometry's whole track up to loop time ``end``: (t, x, y, heading), loop time
        and the start frame (:meth:`~hexotica.control.odometry.Odometer.track`)."""
        return self.odometer.track(end)

    @property
    def warnings_heard(self) -> int:
        """WARNING errors the legs reported in SND_STATUS, over the run."""
        return sum(leg.warnings for leg in self.remote)

    @property
    def recoveries(self) -> int:
        """Moves the proxies re-sent because a slave had lost them (crash recovery)."""
        return sum(leg.recoveries for leg in self.remote)

    async def latched(self) -> list[tuple[str, ErrorRecord]]:
        """Ask every leg its status; the legs with an error latched, by name (a leg that does
        not answer is left out)."""
        out = []
        for leg, name in zip(self.remote, self.names, strict=True):
            with contextlib.suppress(LegFault):
                st = await leg.status()
                if st.error.severity != Severity.NONE:
                    out.append((name, st.error))
        return out

    def fail(self, reason: str) -> None:
        """Fail the robot from outside (a simulated slave's node died, say): every leg is
        braked at once and :meth:`wait` raises."""
        task = asyncio.get_running_loop().create_task(self.driver.fail(RobotFailed(reason)))
        task.add_done_callback(_log_unexpected)
        self._failing.append(task)  # awaited on close: the brake is never cut short
        self._tick_event.set()

    # -- the tick ------------------------------------------------------------------------------

    async def _tick(self) -> None:
        await self.driver.tick()
        if self._telemetry:
            self._telemetry.put(self.snapshot())
        event, self._tick_event = self._tick_event, asyncio.Event()
        event.set()

    def _tick_task_done(self, task: asyncio.Task[None]) -> None:
        if task.cancelled():
            return
        exc = task.exception()
        if exc is not None:  # a bug, not a leg fault: the robot is no longer driven
            failure = RobotFailed(f"the gait task died: {exc!r}")
            failure.__cause__ = exc
            self.driver.modes.fail(failure)
            self._tick_event.set()

    def _check_alive(self) -> None:
        mode = self.driver.mode
        if mode is Mode.FAILED or mode is Mode.CLOSED:
            raise self.driver.modes.refusal()


def _log_unexpected(task: asyncio.Task[None]) -> None:
    if not task.cancelled() and task.exception() is not None:
        loop = task.get_loop()
        loop.call_exception_handler({"message": "failing the robot raised", "task": task,
                                     "exception": task.exception()})


def _description(robot: RobotDescription | str | Path | None) -> RobotDescription:
    if isinstance(robot, RobotDescription):
        return robot
    return description.load(robot)


def gait_names() -> list[str]:
    """The gaits :meth:`Robot.change_gait` takes while walking."""
    return list(WALKING_GAITS)


__all__ = ["MIN_MARGIN", "PoseOverridden", "Robot", "RobotBusy", "RobotClosed", "RobotFailed",
           "StopOverridden", "gait_names"]
