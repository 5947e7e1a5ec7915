"""The robot as one object: ``hexotica.Robot``, to embed, steer while it walks, and trust.

Theory of operation
-------------------
A :class:`Robot` is the master controller of the seed, on the running event loop: a
:class:`~hexotica.node.bus_master.BusMaster` on a byte stream, the six
:class:`~hexotica.control.leg_info.LegInfo` proxies, and one gait from the registry
(:mod:`hexotica.control.gaits`) whose ``step()`` a :class:`~hexotica.runtime.FixedRateTask`
calls at the gait rate (50 Hz). Everything an application does is a method call that returns
at once and takes effect at the next tick:

- :meth:`Robot.walk` and :meth:`Robot.drive` set the command. A body velocity
  ``(vx, vy, wz)`` (REP 103: x forward, y left, counter-clockwise; m/s and rad/s) becomes, for
  each leg, the velocity of the body point above its foot, ``v + wz x r``: its direction is
  that leg's direction of travel (DIRN to that leg alone) and its size that leg's stance speed.
  The gait walks at the fastest leg's speed and the others push proportionally slower
  (:class:`~hexotica.control.gait.LegTrack` ``scale``). ``wz`` alone turns the robot in place.
  A new command reaches a leg at its next via point, never mid-move
  (:mod:`hexotica.control.gait`).
- :meth:`Robot.change_gait` drains the gait (every foot to the ground, none lifted again) and
  hands the legs to the new one, which walks them to its start-up positions and goes on.
- :meth:`Robot.stop` drains the gait, then STOP_LEG is broadcast: every leg stops standing.

A tick that raises (a phase that timed out, a leg fault, a slave given up) fails the robot:
STOP_LEG is broadcast, :meth:`Robot.wait` raises that error, and :attr:`Robot.failure` keeps
it. Leaving the ``async with`` block brakes every leg (the bus master's emergency stop: STOP_LEG
broadcast five times, as nothing acknowledges it) on any exit, exception or cancellation
included, then QUITs the slaves if the robot started them (:func:`simulated_robot`) or was told
to.

What the robot knows is in :meth:`Robot.snapshot` and its feeds: :meth:`Robot.telemetry` (a
snapshot per tick), :meth:`Robot.transactions` (every bus transaction). Each feed is a bounded
queue per consumer: a slow consumer misses snapshots, it never slows the robot. The pose
(:attr:`Robot.odometry`) is integrated from the stance strokes the master commands
(:class:`~hexotica.control.odometry.Odometer`), in the frame the robot started in.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import math
import random
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Generic, TypeVar

from hexotica.control import body, description
from hexotica.control.description import RobotDescription
from hexotica.control.gait import RAISED_AHEAD, GaitBase, LegTrack, Paths, StepTimeout
from hexotica.control.gaits import GAITS, WALKING_GAITS, gait_spec, make_gait
from hexotica.control.leg_info import (
    LegErrorLatched,
    LegFault,
    LegInfo,
    RemoteLegs,
    survey,
)
from hexotica.control.odometry import Odometer
from hexotica.control.stability import wave_order
from hexotica.control.wave import Wave
from hexotica.devices import BusFaults, SimBus
from hexotica.errors import HexoticaError
from hexotica.node import arguments as check
from hexotica.node.bus_master import BusMaster, MasterStats
from hexotica.node.telemetry import (
    BusFigures,
    LegPhase,
    LegSnapshot,
    Pose,
    Snapshot,
    Transaction,
    Twist,
)
from hexotica.proto import ErrorRecord, Message, Severity, StopLeg
from hexotica.runtime import FixedRateTask

if TYPE_CHECKING:
    from hexotica.node.simulation import Simulation

T = TypeVar("T")

#: gait handler calls per second
DEFAULT_RATE = 50.0
#: snapshots (or transactions) a feed holds for a consumer that has not read them
FEED_DEPTH = 256
#: the slowest a leg pushes, relative to the fastest (a foot near the turning centre)
MIN_SCALE = 0.2
#: the fastest foot on the wire (PROTOCOL.md: MOVE_LEG's speed is one byte of mm/s)
MAX_FOOT_SPEED = 0.255  # m/s
#: new replies between two computations of the round-trip percentiles in a snapshot
RTT_EVERY = 50
#: gait ticks between two computations of the gait handler's lateness p99 in a snapshot
LATENESS_EVERY = 50
#: how long closing waits for the gait step under way before cancelling it (s)
STEP_GRACE = 2.0
#: the least static stability margin (m, in the nominal model of
#: :func:`~hexotica.control.stability.wave_order`) a gait without some legs must keep
MIN_MARGIN = 0.003


class RobotFailed(HexoticaError):
    """The robot stopped itself: ``cause`` says why (a phase timed out, a leg fault...)."""


class _Mode(enum.Enum):
    STANDING = "standing"
    WALKING = "walking"
    DRAINING = "draining"  # every foot to the ground, then the next gait or a stop
    FAILED = "failed"


class _Feed(Generic[T]):
    """A bounded queue per consumer; the oldest item goes when a consumer falls behind."""

    def __init__(self) -> None:
        self.queues: list[asyncio.Queue[T | None]] = []
        self.closed = False

    def __bool__(self) -> bool:
        return bool(self.queues)

    def put(self, item: T) -> None:
        for q in self.queues:
            if q.full():
                q.get_nowait()
            q.put_nowait(item)

    def close(self) -> None:
        self.closed = True
        for q in self.queues:
            if q.full():
                q.get_nowait()
            q.put_nowait(None)

    async def items(self) -> AsyncIterator[T]:
        if self.closed:
            return
        q: asyncio.Queue[T | None] = asyncio.Queue(FEED_DEPTH)
        self.queues.append(q)
        try:
            while (item := await q.get()) is not None:
                yield item
        finally:
            self.queues.remove(q)


class _ObservedBus:
    """The master's requester for the legs, telling the robot about every transaction."""

    def __init__(self, master: BusMaster, robot: Robot) -> None:
        self.master = master
        self.robot = robot

    async def request(self, addr: int, message: Message) -> Message:
        if not self.robot._transactions:
            return await self.master.request(addr, message)
        per = self.master.stats.slave(addr)
        tries = per.retries
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        reply: Message | None = None
        try:
            reply = await self.master.request(addr, message)
            return reply
        finally:
            rtt = loop.time() - t0 if reply is not None else math.nan
            self.robot._transactions.put(Transaction(
                t0 - self.robot.t0, addr, message, reply, 1 + per.retries - tries, rtt))

    async def broadcast(self, message: Message) -> None:
        t0 = asyncio.get_running_loop().time()
        await self.master.broadcast(message)
        if self.robot._transactions:  # a broadcast has no reply: attempts 1, no round trip
            self.robot._transactions.put(
                Transaction(t0 - self.robot.t0, 0, message, None, 1, math.nan))


class Robot:
    """The robot (see the module docstring). Build it with :func:`simulated_robot` or
    :meth:`connect`, or over your own :class:`BusMaster` and use it as ``async with``."""

    def __init__(
        self,
        master: BusMaster,
        desc: RobotDescription,
        *,
        rate: float = DEFAULT_RATE,
        quit_on_close: bool = False,
        sim: Simulation | None = None,
        gait: str = "tripod",
    ) -> None:
        self.master = master
        self.desc = desc
        self.sim = sim
        self.quit_on_close = quit_on_close
        self.remote = RemoteLegs(_ObservedBus(master, self), desc)
        self.paths = Paths.of(desc.leg.via_points)
        self.stroke = self.paths.stance
        self.ids = [leg.ident for leg in self.remote]
        self.names = [f"{i.module.value} {i.side.value}" for i in self.ids]
        self.hips = tuple(body.hip(desc, i) for i in self.ids)
        self.centres = [body.stance_centre(desc, i)[:2] for i in self.ids]
        self._gait: GaitBase = make_gait(gait, list(self.remote), paths=self.paths)
        self.odometer = Odometer(self.stroke, self.centres)
        self._gait.log.listeners.append(self.odometer.feed)
        self._mode = _Mode.STANDING
        self._next_gait: str | None = None  # while draining: the gait to hand over to
        self._stopped: asyncio.Event | None = None  # set when a drain for stop() is done
        self._command = Twist()
        self._speed = 0.0  # the gait's stance speed, mm/s
        self._steps_before = 0  # steps and cycles of the gaits before this one
        self._cycles_before = 0
        #: what failed the robot (the error itself: a StepTimeout, a LegFault...), and why in
        #: words (the error's own text, or more)
        self.failure: HexoticaError | None = None
        self.failure_text = ""
        #: legs taken out of service: (time since start, leg name, why)
        self.legs_lost: list[tuple[float, str, str]] = []
        self._order: list[int] | None = None  # the wave order while legs are out
        self._to_lift: list[int] = []  # legs taken out, to lift once the others stand
        self.rate = rate
        self._task = FixedRateTask(self._tick, rate, name="robot gait")
        self._ticking: asyncio.Task[None] | None = None
        self._tick_event = asyncio.Event()
        self._telemetry: _Feed[Snapshot] = _Feed()
        self._rtt_cache: tuple[int, float | None, float | None] | None = None
        self._late_cache: tuple[int, float] | None = None
        self._transactions: _Feed[Transaction] = _Feed()
        self.t0 = 0.0
        self._open = False

    # -- construction ------------------------------------------------------------------------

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
        from hexotica.node.bus_master import DEFAULT_MARGIN, DEFAULT_RETRIES

        desc = _description(robot)
        rate_baud = baud or desc.baud
        stream = open_serial(port, rate_baud, rs485=rs485, echo=echo)
        try:
            master = BusMaster(stream, baud=rate_baud,
                               margin=DEFAULT_MARGIN if margin is None else margin,
                               retries=DEFAULT_RETRIES if retries is None else retries,
                               turnaround=desc.turnaround_s(rate_baud),
                               give_up=desc.give_up if give_up is None else give_up)
            async with cls(master, desc, rate=rate, quit_on_close=quit_on_close) as bot:
                yield bot
        finally:
            await stream.close()

    async def __aenter__(self) -> Robot:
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
        await self._stop_ticking()
        try:
            # shielded: a cancelled application must still brake its robot
            await asyncio.shield(self._brake(quit=quit))
        finally:
            self._telemetry.close()
            self._transactions.close()
            self._tick_event.set()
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
            t0 = asyncio.get_running_loop().time() - self.t0
            copies = await self.master.emergency_stop()
            if self._transactions:
                for _ in range(copies):
                    self._transactions.put(Transaction(t0, 0, StopLeg(0xFF), None, 1, math.nan))
            if quit:
                await self.remote.quit_all()

    # -- commands ------------------------------------------------------------------------------

    async def walk(self, gait: str = "tripod", *, speed: float | None = None,
                   alpha: float = 0.0) -> None:
        """Walk ``gait`` at stance speed ``speed`` mm/s (default: the gait's) in direction
        ``alpha`` (rad, counter-clockwise from forward): the seed's terms. Starts walking, or
        re-targets the walk (changing gaits as :meth:`change_gait` does). Returns at once.
        Arguments as :mod:`hexotica.node.arguments` says (TypeError, ValueError)."""
        check.text("walk", "gait", gait)
        speed = None if speed is None else check.number("walk", "speed", speed)
        alpha = check.number("walk", "alpha", alpha)
        spec = gait_spec(gait)
        mm_s = spec.default_speed if speed is None else speed
        if not (math.isfinite(mm_s) and 1 <= mm_s <= 255):
            raise ValueError(f"speed must be 1..255 mm/s, got {speed}")
        if not (math.isfinite(alpha) and abs(alpha) <= math.pi + 1e-4):
            raise ValueError(f"alpha must be a finite angle in -pi..pi rad, got {alpha}")
        v = mm_s / 1000.0
        await self._command_twist(Twist(v * math.cos(alpha), v * math.sin(alpha), 0.0), gait)

    async def drive(self, vx: float, vy: float, wz: float) -> None:
        """Walk with body velocity ``vx`` forward, ``vy`` left (m/s), ``wz`` counter-clockwise
        (rad/s), in the current gait; all zero stops the robot (:meth:`stop`). Returns at once;
        each leg takes the command at its next via point. ValueError if a foot would have to
        push faster than the wire's 255 mm/s; numbers as :mod:`hexotica.node.arguments` says."""
        twist = Twist(check.number("drive", "vx", vx), check.number("drive", "vy", vy),
                      check.number("drive", "wz", wz))
        if twist.is_zero:
            await self.stop()
            return
        await self._command_twist(twist, self._next_gait or self._gait.name)

    async def change_gait(self, name: str) -> None:
        """Walk in gait ``name`` from the next phase where every foot is on the ground; the
        robot does not stop. Standing, the next :meth:`walk` or :meth:`drive` uses it."""
        check.text("change_gait", "name", name)
        spec = gait_spec(name)
        self._check_alive()
        if name == (self._next_gait or self._gait.name):
            return
        if not spec.walks and self.walking:
            raise ValueError(f"{name} is not a walk: stop the robot first")
        if self._order is not None and name != "wave":
            raise ValueError(f"with {len(self.legs_lost)} leg(s) out of service only the wave "
                             f"walks; not {name}")
        if self._mode is _Mode.WALKING or self._mode is _Mode.DRAINING:
            self._next_gait = name
            self._mode = _Mode.DRAINING
            self._stopped = None
        else:
            self._replace_gait(name)

    async def stop(self) -> None:
        """Bring every foot to the ground, then stop every leg (STOP_LEG broadcast); returns
        when the robot stands. :meth:`walk` or :meth:`drive` walks again."""
        self._check_alive()
        self._command = Twist()
        if self._mode is _Mode.WALKING or self._mode is _Mode.DRAINING:
            done = self._stopped = asyncio.Event()
            self._next_gait = None
            self._mode = _Mode.DRAINING
            await done.wait()
            self._check_alive()
        else:
            await self.remote.stop_all()

    async def disable_leg(self, name: str) -> None:
        """Take leg ``name`` (e.g. ``"MID LEFT"``) out of service: lift it clear of the ground
        (where its joints still allow it) and walk on in a wave over the others, in the order
        that keeps the body statically stable. ValueError if no such leg; the robot fails
        (:class:`RobotFailed`) if no stable gait is left without it."""
        check.text("disable_leg", "name", name)
        if name not in self.names:
            raise ValueError(f"no leg {name!r}; one of {', '.join(self.names)}")
        self._check_alive()
        await self._take_out([self.names.index(name)], "taken out of service")
        self._check_alive()

    async def _take_out(self, legs: list[int], why: str,
                        error: HexoticaError | None = None) -> None:
        tracks = self._gait.tracks
        if self._gait.name in GAITS and not GAITS[self._gait.name].walks:
            # a bring-up routine on a stand: nothing to walk on with
            await self._fail(error or RobotFailed(why))
            return
        out = {t.index for t in tracks if not t.enabled} | set(legs)
        keep = [i for i in range(len(tracks)) if i not in out]
        order, margin = wave_order(self.centres, keep, self.stroke)
        lost = ", ".join(self.names[i] for i in sorted(out))
        if margin < MIN_MARGIN:
            text = (f"{why}; no statically stable gait is left without {lost} "
                    f"(best margin {margin * 100:.1f} cm): stopped")
            await self._fail(error or RobotFailed(text), text)
            return
        for i in sorted(set(legs)):
            if not tracks[i].enabled:
                continue
            tracks[i].enabled = False
            self.legs_lost.append((self.now, self.names[i], why))
            self._to_lift.append(i)
        self._order = order
        if self._mode is _Mode.WALKING or self._mode is _Mode.DRAINING:
            # lifted once every other foot is down (now it may be holding the body up)
            self._next_gait = "wave"
            self._mode = _Mode.DRAINING
        else:
            await self._lift()
            self._replace_gait("wave")

    async def _lift(self) -> None:
        """Send the legs taken out clear of the ground (a dead leg may refuse: it is left)."""
        while self._to_lift:
            i = self._to_lift.pop(0)
            with contextlib.suppress(LegFault):
                await self.remote[i].move(RAISED_AHEAD, max(self._gait.air_speed, 60))

    def _index_of(self, slave: int, leg: int) -> int:
        for i, info in enumerate(self.remote):
            if info.slave_num == slave and info.leg_num == leg:
                return i
        raise ValueError(f"no leg {leg} on slave {slave}")

    async def halt(self) -> None:
        """Stop driving the gait at once, without bringing the feet down first, and brake
        every leg (STOP_LEG broadcast): the end of a batch walk, whose last instant is then
        what it was. The robot cannot walk again."""
        await self._stop_ticking()
        self._mode = _Mode.STANDING
        await self.remote.stop_all()

    async def wait(self, *, steps: int | None = None, seconds: float | None = None) -> None:
        """Return after ``steps`` more gait steps (phases) or ``seconds`` of loop time,
        whichever comes first (at least one of them). Raises :class:`RobotFailed` (its
        ``__cause__`` the error) if the robot fails meanwhile, or has already. ``steps`` a
        whole number >= 0, ``seconds`` a finite number >= 0 (:mod:`hexotica.node.arguments`)."""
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
                    if target is not None and self.steps >= target:
                        return
                    if not self._open:
                        raise RobotFailed("the robot is closed")
                    await self._tick_event.wait()
        self._check_alive()

    # -- state ---------------------------------------------------------------------------------

    @property
    def now(self) -> float:
        """Seconds since the robot started, on its loop's clock."""
        return asyncio.get_running_loop().time() - self.t0

    @property
    def gait(self) -> str:
        """The gait walking now (during a change, the old one until the new takes over)."""
        return self._gait.name

    @property
    def gait_object(self) -> GaitBase:
        return self._gait

    @property
    def command(self) -> Twist:
        return self._command

    @property
    def walking(self) -> bool:
        return self._mode is _Mode.WALKING or self._mode is _Mode.DRAINING

    @property
    def steps(self) -> int:
        """Gait steps (phases) completed, over every gait walked."""
        return self._steps_before + self._gait.steps

    @property
    def cycles(self) -> int:
        """Full gait cycles completed, over every gait walked."""
        return self._cycles_before + self._gait.cycles

    @property
    def odometry(self) -> Pose:
        """Where the commanded stance strokes have carried the body (start frame, REP 103)."""
        _, x, y, h = self.odometer.pose_at(asyncio.get_running_loop().time())
        return Pose(x, y, body.wrap(h))

    @property
    def legs(self) -> tuple[LegSnapshot, ...]:
        """Each leg's last command, report and error, as the master knows them."""
        return tuple(self._leg_snapshot(t, leg) for t, leg in zip(self._gait.tracks,
                                                                   self.remote, strict=True))

    @property
    def stats(self) -> BusFigures:
        """The bus master's counters (the round-trip percentiles are recomputed every
        ``RTT_EVERY`` new replies: a percentile over thousands of samples is the dearest part
        of a snapshot)."""
        st = self.master.stats
        if self._rtt_cache is None or st.replies - self._rtt_cache[0] >= RTT_EVERY:
            self._rtt_cache = (st.replies, _ms(st.rtt(50)), _ms(st.rtt(99)))
        _, p50, p99 = self._rtt_cache
        return BusFigures(st.requests, st.replies, st.retries, st.timeouts, st.naks,
                          st.unreachable, st.broadcasts, p50, p99)

    @property
    def master_stats(self) -> MasterStats:
        """The bus master's own statistics (per slave, round trips...)."""
        return self.master.stats

    def snapshot(self) -> Snapshot:
        """The robot now."""
        tracks = self._gait.tracks
        feet = tuple(
            body.via_point(self.desc, ident, t.via if t.via is not None else 0, t.alpha_sent)
            for t, ident in zip(tracks, self.ids, strict=True))
        # the percentile over the task's window is recomputed every LATENESS_EVERY ticks (at
        # 50 Hz it was most of a snapshot's cost, as the round trips' were), and at every new
        # tick while there are fewer (then it is cheap, and the first second shows one)
        st = self._task.stats
        cached = self._late_cache
        if cached is None or (st.ticks != cached[0] and (
                st.ticks - cached[0] >= LATENESS_EVERY or st.ticks <= LATENESS_EVERY)):
            self._late_cache = cached = (st.ticks, st.lateness_p99)
        late = cached[1]
        return Snapshot(
            t=self.now, gait=self._gait.name, walking=self.walking, command=self._command,
            speed=self._speed, steps=self.steps, cycles=self.cycles, pose=self.odometry,
            legs=self.legs, hips=self.hips, feet_commanded=feet, bus=self.stats,
            lateness_p99_ms=_ms(late),
            sim=self.sim.truth() if self.sim is not None else None,
        )

    async def telemetry(self) -> AsyncIterator[Snapshot]:
        """A snapshot per gait tick, until the robot closes (see the module docstring)."""
        async for snap in self._telemetry.items():
            yield snap

    async def transactions(self) -> AsyncIterator[Transaction]:
        """Every bus transaction the legs make, until the robot closes."""
        async for tr in self._transactions.items():
            yield tr

    # -- the tick ------------------------------------------------------------------------------

    async def _tick(self) -> None:
        try:
            try:
                if self._mode is _Mode.WALKING:
                    await self._gait.step()
                elif self._mode is _Mode.DRAINING and await self._gait.drain_step():
                    await self._drained()
            except StepTimeout as exc:
                late = [self.names.index(name) for name, _, _ in exc.late]
                await self._take_out(late, str(exc), exc)
            except LegErrorLatched as exc:
                if exc.severity is not Severity.FATAL:
                    raise
                await self._take_out([self._index_of(exc.slave, exc.leg or 0)], str(exc), exc)
        except HexoticaError as exc:
            await self._fail(exc)
        if self._telemetry:
            self._telemetry.put(self.snapshot())
        event, self._tick_event = self._tick_event, asyncio.Event()
        event.set()

    async def _drained(self) -> None:
        await self._lift()
        if self._next_gait is not None:
            old = self._gait
            self._replace_gait(self._next_gait)
            self._gait.adopt(old.tracks)
            self._set_gait_speed()
            self._next_gait = None
            self._mode = _Mode.WALKING
            return
        await self.remote.stop_all()
        self._mode = _Mode.STANDING
        if self._stopped is not None:
            self._stopped.set()
            self._stopped = None

    def _replace_gait(self, name: str) -> None:
        old = self._gait
        if self._order is not None:
            if name != "wave":
                raise ValueError(f"with {len(self.legs_lost)} leg(s) out of service only the "
                                 f"wave walks; not {name}")
            new: GaitBase = Wave(list(self.remote), paths=self.paths,
                                 order=[(self.ids[i].module, self.ids[i].side)
                                        for i in self._order])
        else:
            new = make_gait(name, list(self.remote), paths=self.paths)
        for mine, theirs in zip(new.tracks, old.tracks, strict=True):
            mine.take_state(theirs)
        new.log = old.log
        new.faults = old.faults
        self._steps_before += old.steps
        self._cycles_before += old.cycles
        self._gait = new

    async def _fail(self, exc: HexoticaError, text: str | None = None) -> None:
        self.failure = exc
        self.failure_text = str(exc) if text is None else text
        self._mode = _Mode.FAILED
        self._task.stop()
        await asyncio.shield(self._brake(quit=False))
        if self._stopped is not None:
            self._stopped.set()

    def _tick_task_done(self, task: asyncio.Task[None]) -> None:
        if task.cancelled() or self.failure is not None:
            return
        exc = task.exception()
        if exc is not None:  # a bug, not a leg fault: the robot is no longer driven
            self.failure = RobotFailed(f"the gait task died: {exc!r}")
            self.failure.__cause__ = exc
            self.failure_text = str(self.failure)
            self._mode = _Mode.FAILED
            self._tick_event.set()

    def fail(self, reason: str) -> None:
        """Fail the robot from outside (a simulated slave's node died, say): the next tick
        brakes every leg and :meth:`wait` raises."""
        if self.failure is None:
            self.failure = RobotFailed(reason)
            self.failure_text = reason
            self._mode = _Mode.FAILED
            self._task.stop()
            self._tick_event.set()

    def _check_alive(self) -> None:
        if self.failure is not None:
            raise RobotFailed(f"robot failed: {self.failure_text}") from self.failure

    async def _command_twist(self, twist: Twist, gait: str) -> None:
        self._check_alive()
        alphas, scales, fastest = self.leg_commands(twist)
        self._command = twist
        self._speed = fastest * 1000.0
        if self._mode is _Mode.STANDING:
            if gait != self._gait.name:
                self._replace_gait(gait)
        elif gait != (self._next_gait or self._gait.name):
            await self.change_gait(gait)
        for track in self._gait.tracks:
            track.alpha, track.scale = alphas[track.index], scales[track.index]
        self._set_gait_speed()
        if self._mode is _Mode.STANDING:
            self._mode = _Mode.WALKING
        elif self._mode is _Mode.DRAINING and self._next_gait is None:
            self._next_gait = self._gait.name  # a stop under way: walk on instead

    def _set_gait_speed(self) -> None:
        """The commanded speed, as far as the gait's swing can keep up with it (a gait whose
        swing would pass 255 mm/s walks at the fastest speed it can)."""
        speed = self._speed or gait_spec(self._gait.name.split(" ")[0]).default_speed
        self._gait.set_speed(min(speed, self._gait.max_speed))

    def leg_commands(self, twist: Twist) -> tuple[list[float], list[float], float]:
        """Per leg, the direction of travel (rad) and stance-speed scale for body velocity
        ``twist``, and the fastest foot's speed (m/s); see the module docstring."""
        vel = [(twist.vx - twist.wz * cy, twist.vy + twist.wz * cx) for cx, cy in self.centres]
        speeds = [math.hypot(vx, vy) for vx, vy in vel]
        fastest = max(speeds)
        if fastest > MAX_FOOT_SPEED:
            raise ValueError(f"{twist} needs a foot speed of {fastest * 1000:.0f} mm/s; the "
                             f"wire allows {MAX_FOOT_SPEED * 1000:.0f}")
        if fastest * 1000.0 < 1.0:
            raise ValueError(f"{twist} is slower than the wire's 1 mm/s foot speed")
        alphas = [math.atan2(vy, vx) if s > 0 else 0.0 for (vx, vy), s in zip(vel, speeds,
                                                                             strict=True)]
        scales = [max(MIN_SCALE, s / fastest) for s in speeds]
        return alphas, scales, fastest

    def _leg_snapshot(self, t: LegTrack, leg: LegInfo) -> LegSnapshot:
        if not t.enabled:
            phase = LegPhase.LIFTED
        elif t.reported is None:
            phase = LegPhase.IDLE
        elif t.on_ground:
            phase = LegPhase.STANCE
        else:
            phase = LegPhase.SWING
        st = leg.last_status
        error = leg.last_error if st is None or st.error.severity != Severity.NONE else (
            ErrorRecord.NONE)
        return LegSnapshot(
            name=t.name, slave=leg.slave_num, leg=leg.leg_num, via=t.via, phase=phase,
            in_position=t.reached and t.via is not None, alpha=t.alpha_sent, speed=t.speed,
            error=error, enabled=t.enabled)


def _ms(seconds: float) -> float | None:
    return None if math.isnan(seconds) else round(seconds * 1000.0, 4)


def _description(robot: RobotDescription | str | Path | None) -> RobotDescription:
    if isinstance(robot, RobotDescription):
        return robot
    return description.load(robot)


@asynccontextmanager
async def simulated_robot(
    *,
    seed: int = 0,
    robot: RobotDescription | str | Path | None = None,
    faults: BusFaults | str | None = None,
    rate: float = DEFAULT_RATE,
    observe_hz: float = 50.0,
    margin: float | None = None,
    give_up: float | None = None,
) -> AsyncIterator[Robot]:
    """A :class:`Robot` whose slaves are simulated on the running loop: a
    :class:`~hexotica.devices.SimBus` at the description's baud (with ``faults``, a
    :class:`~hexotica.devices.BusFaults` or its text form), one simulated slave per
    ``[[slaves]]`` entry, the master. Virtual time under :func:`hexotica.runtime.run_virtual`
    (as fast as the CPU allows; the same seed replays exactly), real time under
    :func:`hexotica.runtime.run_precise`. ``robot.sim`` is the simulation (ground truth).
    On exit the robot brakes, QUITs the slaves and the bus closes."""
    bot = build_simulated_robot(seed=seed, robot=robot, faults=faults, rate=rate,
                                observe_hz=observe_hz, margin=margin, give_up=give_up)
    async with run_simulated(bot):
        yield bot


def build_simulated_robot(
    *,
    seed: int = 0,
    robot: RobotDescription | str | Path | None = None,
    faults: BusFaults | str | None = None,
    rate: float = DEFAULT_RATE,
    observe_hz: float = 50.0,
    margin: float | None = None,
    gait: str = "tripod",
    give_up: float | None = None,
) -> Robot:
    """The parts of :func:`simulated_robot`, not yet running (call in the running loop; then
    ``async with run_simulated(robot)``)."""
    from hexotica.node.simulation import Simulation, sim_margin
    from hexotica.node.slave import simulated_slave

    desc = _description(robot)
    line_faults = BusFaults.parse(faults) if isinstance(faults, str) else faults
    bus = SimBus(desc.baud, faults=line_faults or BusFaults(), rng=random.Random(seed))
    sim = Simulation(desc, bus, observe_hz=observe_hz)
    for spec in desc.slaves:
        node, joints = simulated_slave(bus.attach(f"slave{spec.address}"), desc, spec.address,
                                       seed=seed)
        sim.add(node, joints)
    master = BusMaster(bus.attach("master"), baud=desc.baud, seq_start=seed % 256,
                       turnaround=desc.turnaround_s(desc.baud),
                       margin=sim_margin() if margin is None else margin,
                       give_up=desc.give_up if give_up is None else give_up)
    return Robot(master, desc, rate=rate, quit_on_close=True, sim=sim, gait=gait)


@asynccontextmanager
async def run_simulated(bot: Robot) -> AsyncIterator[Robot]:
    """Serve the simulated slaves of ``bot`` (from :func:`build_simulated_robot`), run the
    robot, and on exit brake it, QUIT the slaves and close the bus."""
    sim = bot.sim
    assert sim is not None, "run_simulated needs a robot from build_simulated_robot"
    sim.start(bot)
    try:
        async with bot:
            yield bot
    finally:
        await sim.close()
        sim.bus.close()


def gait_names() -> list[str]:
    """The gaits :meth:`Robot.change_gait` takes while walking."""
    return list(WALKING_GAITS)


__all__ = ["Robot", "RobotFailed", "gait_names", "simulated_robot"]
