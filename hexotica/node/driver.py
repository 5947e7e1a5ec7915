"""The gait driver: what the Robot's commands and ticks do to the gait, mode by mode.

Theory of operation
-------------------
A :class:`GaitDriver` owns the gait walking now, the mode (:mod:`hexotica.node.modes`, the only
place it changes), the command, and the legs out of service. The Robot's commands call it and
return at once, except :meth:`GaitDriver.stop`, which waits for the tick that finds every foot
on the ground; each gait tick calls :meth:`GaitDriver.tick`:

- WALKING: one step of the gait's handler.
- STOPPING, CHANGING, TAKING_OUT (draining): one step of bringing every foot to the ground
  (:meth:`~hexotica.control.gait.GaitBase.drain_step`). Once every foot is down the legs taken
  out are lifted clear, and then a stop broadcasts STOP_LEG and stands, a change hands the legs
  to the selected gait (:meth:`~hexotica.control.gait.GaitBase.adopt`), which walks on.

A call may come while a tick awaits the bus: the tick acts on the mode it finds after each
await, so a drain overridden while it brakes walks on, and a stop that comes during a change's
hand-over drains (at once: every foot is down) at the next tick.

A leg that holds a phase up past its timeout or latches a FATAL error is taken out, as
:meth:`GaitDriver.take_out` does for ``disable_leg``: the wave walks on over the others in the
order that keeps the body stable by the widest margin, or, if none keeps
:data:`MIN_MARGIN`, the robot fails standing: FAILING drains as a stop does (the legs lost left
out: a dead leg cannot be waited for), brakes once every other foot is down, and then it has
FAILED; a drain that has not ended within :data:`FAIL_DRAIN_S` brakes where the feet are. Any
other failure brakes every leg at once (the ``brake`` callback). The first error is kept: what
failed the robot is what it reports.
"""

from __future__ import annotations

import contextlib
from collections.abc import Awaitable, Callable, Sequence

from hexotica.control import body
from hexotica.control.body import Twist
from hexotica.control.description import RobotDescription
from hexotica.control.gait import (
    LIFT_OFF,
    RAISED_AHEAD,
    RAISED_BEHIND,
    GaitBase,
    Paths,
    StepTimeout,
)
from hexotica.control.gaits import gait_spec, make_gait
from hexotica.control.leg_info import LegErrorLatched, LegFault, RemoteLegs
from hexotica.control.posing import BodyPose, PoseLimits, Posing
from hexotica.control.shift import ShiftWave, plan_for
from hexotica.control.shift_plan import ShiftPlan
from hexotica.control.stability import wave_order
from hexotica.control.steer import Limits, Steering
from hexotica.control.wave import Wave
from hexotica.errors import HexoticaError
from hexotica.node.modes import (
    DRAINING,
    MOVING,
    Event,
    Mode,
    Modes,
    PoseOverridden,
    RobotClosed,
    RobotFailed,
    StopOverridden,
    StopWaiters,
)
from hexotica.proto import Severity

#: the least static stability margin (m, in the nominal model of
#: :func:`~hexotica.control.stability.wave_order`) a gait without some legs must keep
MIN_MARGIN = 0.003
#: below this nominal margin (m) of the plain wave, the legs left walk the shifting wave
#: (:mod:`hexotica.control.shift`) if it keeps more
SHIFT_ABOVE = 0.015
#: the longest a failing robot's feet take to come down before it brakes where they are (s;
#: a stop's stance strokes end short, a swing lands in well under a second)
FAIL_DRAIN_S = 5.0


class GaitDriver:
    """The gait, the mode and the command of one robot (see the module docstring). ``brake``
    stops every leg at once (the bus master's emergency stop); ``now`` is the robot's time."""

    def __init__(self, legs: RemoteLegs, desc: RobotDescription, *, gait: str,
                 brake: Callable[[], Awaitable[None]], now: Callable[[], float],
                 rate: float) -> None:
        self.legs = legs
        self.paths = Paths.of(desc.leg.via_points)
        self.stroke = self.paths.stance
        self.ids = [leg.ident for leg in legs]
        self.names = [f"{i.module.value} {i.side.value}" for i in self.ids]
        #: each foot's stance centre (body frame, m): where the twist-to-leg rule puts it
        self.centres = [body.stance_centre(desc, i)[:2] for i in self.ids]
        self.modes = Modes()
        self.gait: GaitBase = make_gait(gait, list(legs), paths=self.paths)
        #: the steering (issue 16): every move of a walking gait is aimed by it
        self.steering = Steering(desc, self.ids, rate=rate)
        self.steering.attach(self.gait)
        #: what the gait object is: its registry name and the wave order it was made for
        self._made: tuple[str, tuple[int, ...] | None] = (gait, None)
        #: the gait the next walk uses, and the one a drain hands the legs over to
        self.selected = gait
        self.command = Twist()
        self.speed = 0.0  # the commanded stance speed of the fastest foot, mm/s (0: default)
        #: legs taken out of service: (time since start, leg name, why)
        self.legs_lost: list[tuple[float, str, str]] = []
        self._order: list[int] | None = None  # the wave order while legs are out
        #: while legs are out: whether the shifting wave walks them (the plain wave keeps less
        #: margin: :func:`~hexotica.control.shift.plan_for`), and the plan it walks
        self._shift = False
        self._plan: ShiftPlan | None = None
        self._desc = desc
        self._rate = rate
        self._to_lift: list[int] = []  # legs taken out, to lift once the others stand
        #: while FAILING: why (without how it ended), and the time by which it brakes
        self._failing: tuple[str, float] = ("", 0.0)
        self._stops = StopWaiters()
        #: the body's posing (``pose_body``), whoever awaits it, and whether the feet stand
        #: where a pose left them (off the gait's model: the next walk re-adopts them)
        self.posing = Posing(desc, self.ids, rate=rate)
        self._poses = StopWaiters()
        self._posed = False
        self._brake = brake
        self._now = now
        #: handler calls, steps and cycles of the gaits walked before this one
        self._calls_before = self._steps_before = self._cycles_before = 0

    # -- what the Robot reads --------------------------------------------------------------------

    @property
    def mode(self) -> Mode:
        return self.modes.mode

    @property
    def moving(self) -> bool:
        """Walking, or draining to a stop or to another gait."""
        return self.modes.mode in MOVING

    @property
    def limits(self) -> Limits:
        """The envelope :meth:`walk` accepts, in the gait selected (the one walking, or the one
        a change hands over to; :class:`~hexotica.control.steer.Limits`)."""
        return self.steering.limits(self.gait if self._made[0] == self.selected
                                    else self.selected)

    @property
    def pose_limits(self) -> PoseLimits:
        """The envelope :meth:`pose` accepts (:class:`~hexotica.control.posing.PoseLimits`)."""
        return self.posing.limits

    def body_pose(self) -> BodyPose | None:
        """Where the body stands over the nominal stance while a pose holds (posing, or
        standing after one), else None."""
        if self.modes.mode is not Mode.POSING and not (
                self._posed and self.modes.mode is Mode.STANDING):
            return None
        return self.posing.current(self._loop_now())

    @property
    def steps(self) -> int:
        return self._steps_before + self.gait.steps

    @property
    def cycles(self) -> int:
        return self._cycles_before + self.gait.cycles

    @property
    def calls(self) -> int:
        """Gait handler calls, over every gait walked."""
        return self._calls_before + self.gait.calls

    # -- commands ----------------------------------------------------------------------------

    def walk(self, twist: Twist, gait: str, *, envelope: bool = False) -> None:
        """Walk with body velocity ``twist`` in ``gait`` (inside :attr:`limits` if
        ``envelope``); everything is checked before anything changes (ValueError, or the
        refusal of a failed or closed robot)."""
        self.modes.check(Event.WALK)
        self._check_gait(gait, walking=self.moving)
        plan = self._plan_for(twist)  # with legs out: the plan for the twist's heading
        if envelope:
            self.steering.check(self.steering.limits(gait), twist.vx, twist.vy, twist.wz)
        cmd = body.leg_commands(twist, self.centres)
        if gait != self.selected:
            self.change_gait(gait)
        before = self.modes.on(Event.WALK)
        if before is Mode.STANDING and self._posed:
            self._readopt()
        if before is Mode.STOPPING:
            self._stops.release(StopOverridden(
                f"stop overridden: walking on at {twist} before the robot stood"))
        if plan is not None and plan is not self._plan:  # a new heading: drain, walk it
            self._plan = plan
            if before is Mode.STANDING:
                self._replace_gait(self.selected)
            elif self.modes.mode is Mode.WALKING:
                self.modes.on(Event.CHANGE_GAIT)
        self.command, self.speed = twist, cmd.fastest * 1000.0
        self.steering.command(twist.vx, twist.vy, twist.wz)
        for track in self.gait.tracks:  # steered: a slower leg takes a shorter stroke
            track.alpha, track.scale = cmd.alphas[track.index], 1.0
        self._set_gait_speed()

    def change_gait(self, name: str) -> None:
        """Select gait ``name``: standing, at once; walking, from the next moment every foot is
        on the ground (a drain); stopping, for the next walk."""
        self.modes.check(Event.CHANGE_GAIT)
        self._check_gait(name, walking=self.moving)
        if name == self.selected:
            return
        self.selected = name
        if self.modes.on(Event.CHANGE_GAIT) is Mode.STANDING:
            self._replace_gait(name)

    async def stop(self) -> None:
        """Drain, brake, stand; every caller returns once the robot stands (or raises: the
        module docstring of :mod:`hexotica.node.modes`)."""
        self.modes.on(Event.STOP)
        self.command, self.speed = Twist(), 0.0
        self.steering.command(0.0, 0.0, 0.0)
        if self.modes.mode is Mode.POSING:  # the pose ends where the feet are
            self.posing.halt()
            self._poses.release(PoseOverridden(
                "pose_body overridden: stop() ended the pose where the feet were"))
        if self.modes.mode is Mode.STOPPING or self.modes.mode is Mode.POSING:
            await self._stops.wait()

    async def pose(self, target: BodyPose, roll: float = 0.0, pitch: float = 0.0) -> None:
        """Move the standing body to ``target`` (:mod:`hexotica.control.posing`); returns once
        it is there, every foot down. ValueError naming the bound outside the workspace (or
        with legs out of service), :class:`~hexotica.node.modes.RobotBusy` unless standing or
        posing; a pose under way is re-aimed (its waiters raise
        :class:`~hexotica.node.modes.PoseOverridden`)."""
        self.modes.check(Event.POSE)
        self.posing.check(target.x, target.y, target.z, target.yaw, roll, pitch)
        if self._order is not None:
            lost = ", ".join(name for _, name, _ in self.legs_lost)
            raise ValueError(f"pose_body refused: with {lost} out of service the body is not "
                             "posed")
        if self.modes.on(Event.POSE) is Mode.POSING:
            self._poses.release(PoseOverridden(f"pose_body overridden: re-aimed at {target}"))
        self.posing.aim(target, self.gait.tracks, self.steering.rest)
        await self._poses.wait()

    async def take_out(self, legs: Sequence[int], why: str,
                       error: HexoticaError | None = None) -> None:
        """Take ``legs`` out of service (the module docstring); the robot fails if no stable
        gait is left without them."""
        if self.modes.mode is Mode.POSING and error is not None:
            await self.fail(error)  # a leg lost while the body moves over its feet
            return
        self.modes.check(Event.TAKE_OUT)
        self.posing.forget()
        tracks = self.gait.tracks
        if not gait_spec(self.selected).walks or not gait_spec(self._made[0]).walks:
            await self.fail(error or RobotFailed(f"{why} (in {self.gait.name}, not a walk)"))
            return
        out = {t.index for t in tracks if not t.enabled} | set(legs)
        keep = [i for i in range(len(tracks)) if i not in out]
        order, margin = wave_order(self.centres, keep, self.stroke)
        shift = False
        if margin < SHIFT_ABOVE:  # the body shift before each lift does better
            planned = plan_for(self.centres, keep, self.stroke / 2)
            if planned is not None and planned.margin > margin:
                order, margin, self._plan = planned.order, planned.margin, planned
                shift = True
                heading = _heading(self.command)  # walking on the way the command goes
                if heading not in (None, "forward"):
                    self._plan = plan_for(self.centres, keep, self.stroke / 2,
                                          heading) or planned
        if margin < MIN_MARGIN:
            lost = ", ".join(self.names[i] for i in sorted(out))
            text = (f"{why}; no statically stable gait is left without {lost} "
                    f"(best margin {round(margin * 100, 1) + 0.0:.1f} cm)")  # never "-0.0"
            await self._fail_standing(error or RobotFailed(text), text, legs)
            return
        self._shift = shift
        for i in sorted(set(legs)):
            if tracks[i].enabled:
                tracks[i].enabled = False
                self.legs_lost.append((self._now(), self.names[i], why))
                self._to_lift.append(i)
        self._order = order
        self.selected = "wave"
        self.modes.on(Event.TAKE_OUT)

    async def fail(self, exc: HexoticaError, text: str | None = None) -> None:
        """Fail the robot with ``exc`` (the first error is the one kept), brake every leg, and
        release whoever waits for a stop."""
        failing = self.modes.mode is Mode.FAILING
        if self.modes.fail(exc, text):
            if failing:  # the drain ends here: the text says so
                self.modes.failure_text = f"{self._failing[0]}: braked at once on {exc}"
            self._stops.release(self.modes.refusal())
            self._poses.release(self.modes.refusal())
            await self._brake()

    async def _fail_standing(self, exc: HexoticaError, text: str, legs: Sequence[int]) -> None:
        """Fail the robot once every foot but those of ``legs`` is down (the module
        docstring); standing, at once."""
        if self.modes.mode not in MOVING:
            await self.fail(exc, f"{text}: stopped")
            return
        if self.modes.fail(exc, f"{text}: stopping, the feet to the ground first",
                           event=Event.LOST):
            for i in legs:  # not waited for: a dead leg does not come down
                self.gait.tracks[i].enabled = False
            self.command, self.speed = Twist(), 0.0
            self.steering.command(0.0, 0.0, 0.0)
            self._failing = (text, self._now() + FAIL_DRAIN_S)

    async def _failed(self, how: str) -> None:
        """A failing robot has braked: it has failed; whoever waits for it is released."""
        self.modes.failed(f"{self._failing[0]}: {how}")
        self._stops.release(self.modes.refusal())

    async def until_failed(self) -> None:
        """Wait while the robot is failing (its feet coming down); raises RobotFailed once it
        has failed (at most :data:`FAIL_DRAIN_S` and a brake later)."""
        if self.modes.mode is Mode.FAILING:
            await self._stops.wait()
        if self.modes.mode is Mode.FAILED:
            raise self.modes.refusal()

    def close(self, why: str) -> None:
        """No more commands (RobotClosed), whoever waits for a stop is released."""
        self.modes.close(why)
        self._stops.release(RobotClosed(why))
        self._poses.release(RobotClosed(why))

    # -- the tick ----------------------------------------------------------------------------

    async def tick(self) -> None:
        """One gait tick (the module docstring); an error fails the robot."""
        try:
            try:
                if self.modes.mode in MOVING and self.gait.steered:
                    steering = self.steering.tick(self.gait)  # None: nothing to do
                    if steering is not None:
                        await steering
                if self.modes.mode is Mode.FAILING and self._now() > self._failing[1]:
                    await self._brake()
                    await self._failed(f"braked after {FAIL_DRAIN_S:.0f} s with a foot still "
                                       "in the air")
                elif self.modes.mode is Mode.POSING:
                    if await self.posing.step(self.gait):
                        self._posed_done()
                elif self.modes.mode is Mode.WALKING:
                    await self.gait.step()
                elif self.modes.mode in DRAINING and await self.gait.drain_step():
                    await self._drained()
            except StepTimeout as exc:
                late = [self.names.index(name) for name, _, _ in exc.late]
                await self.take_out(late, str(exc), exc)
            except LegErrorLatched as exc:
                if exc.severity is not Severity.FATAL:
                    raise
                await self.take_out([self._index_of(exc.slave, exc.leg or 0)], str(exc), exc)
        except (RobotFailed, RobotClosed):
            pass  # a take-out refused: the robot has failed or closed meanwhile
        except HexoticaError as exc:
            await self.fail(exc)

    async def _drained(self) -> None:
        if self.modes.mode is Mode.FAILING:
            await self._brake()
            await self._failed("stopped standing, every other foot down")
            return
        await self._lift()
        if self.modes.mode is Mode.STOPPING:
            await self.legs.stop_all()
            if self.modes.mode is Mode.STOPPING:  # nothing walked on while it braked
                if self._made != self._wanted():
                    self._replace_gait(self.selected)
                self.modes.on(Event.DRAINED)
                self._stops.release()
                return
        if self.modes.mode is Mode.CHANGING or self.modes.mode is Mode.TAKING_OUT:
            old = self.gait
            self._replace_gait(self.selected)
            self.gait.adopt(old.tracks)
            self.modes.on(Event.DRAINED)
        # else: a stop came while the legs were handed over: the next tick drains and brakes

    def _posed_done(self) -> None:
        """The pose is done, every foot down: the steering learns where they stand."""
        for i, at in enumerate(self.posing.rest):
            self.steering.rest[i] = at
            self.steering.strokes[i] = None
        self._posed = True
        self.modes.on(Event.POSED)
        self._poses.release()
        self._stops.release()

    def _readopt(self) -> None:
        """A walk after a pose: the selected gait takes the legs over where they stand, as after
        a gait change (:meth:`~hexotica.control.gait.GaitBase.adopt`: through the air, a leg at
        a time, to its start-up positions)."""
        old = self.gait
        self._replace_gait(self.selected)
        self.gait.adopt(old.tracks)
        plan = self.gait.reposition_plan
        if not self.gait.steered and plan is not None:
            # the shifting wave starts from every foot at its lift-off point and pushes a foot
            # there on the ground: a posed foot steps there through the air instead (lifted to
            # raised behind, put down at lift-off, direction 0), a leg at a time
            for i, at in enumerate(self.steering.rest):
                if at is not None and i in plan:
                    plan[i] = [RAISED_BEHIND, LIFT_OFF]
                    self.steering.rest[i] = None
        self._posed = False
        self.posing.forget()

    async def _lift(self) -> None:
        """Send the legs taken out clear of the ground (a dead leg may refuse: it is left)."""
        while self._to_lift:
            i = self._to_lift.pop(0)
            with contextlib.suppress(LegFault):
                await self.legs[i].move(RAISED_AHEAD, max(self.gait.air_speed, 60))

    # -- helpers -----------------------------------------------------------------------------

    def _plan_for(self, twist: Twist) -> ShiftPlan | None:
        """While the shifting wave walks: its plan for ``twist``, straight forward, backward,
        left or right (ValueError for any other twist); else None."""
        if not self._shift or self._plan is None:
            return None
        lost = ", ".join(name for _, name, _ in self.legs_lost)
        heading = _heading(twist)
        if heading is None:
            raise ValueError(f"with {lost} out of service the shifting wave walks straight "
                             f"forward, backward, left or right only, not {twist}")
        if heading == self._plan.heading:
            return self._plan
        plan = plan_for(self.centres, sorted(self._plan.legs), self.stroke / 2, heading)
        if plan is None:
            raise ValueError(f"with {lost} out of service the shifting wave has no plan that "
                             f"walks {heading}")
        return plan

    def _check_gait(self, name: str, *, walking: bool) -> None:
        spec = gait_spec(name)
        if not spec.walks and walking:
            raise ValueError(f"{name} is not a walk: stop the robot first")
        if self._order is not None and name != "wave":
            raise ValueError(f"with {len(self.legs_lost)} leg(s) out of service only the wave "
                             f"walks; not {name}")

    def _wanted(self) -> tuple[str, tuple[int, ...] | None]:
        return self.selected, None if self._order is None else tuple(self._order)

    def _replace_gait(self, name: str) -> None:
        old = self.gait
        if self._order is not None and self._shift and self._plan is not None:
            new: GaitBase = ShiftWave(
                list(self.legs), paths=self.paths,
                order=[(self.ids[i].module, self.ids[i].side) for i in self._order],
                desc=self._desc, ids=self.ids, plan=self._plan, rate=self._rate)
        elif self._order is not None:
            new = Wave(list(self.legs), paths=self.paths,
                                 order=[(self.ids[i].module, self.ids[i].side)
                                        for i in self._order])
        else:
            new = make_gait(name, list(self.legs), paths=self.paths)
        for mine, theirs in zip(new.tracks, old.tracks, strict=True):
            mine.take_state(theirs)
        new.log = old.log
        new.faults = old.faults
        self.steering.attach(new)
        self._calls_before += old.calls
        self._steps_before += old.steps
        self._cycles_before += old.cycles
        self.gait = new
        self._made = (name, None if self._order is None else tuple(self._order))
        self._set_gait_speed()

    def _set_gait_speed(self) -> None:
        """The commanded speed, as far as the gait's swing can keep up with it (a gait whose
        swing would pass 255 mm/s walks at the fastest speed it can)."""
        speed = self.speed or gait_spec(self.selected).default_speed
        self.gait.set_speed(min(speed, self.gait.max_speed))

    @staticmethod
    def _loop_now() -> float:
        import asyncio

        return asyncio.get_running_loop().time()

    def _index_of(self, slave: int, leg: int) -> int:
        for i, info in enumerate(self.legs):
            if info.slave_num == slave and info.leg_num == leg:
                return i
        raise ValueError(f"no leg {leg} on slave {slave}")


def _heading(twist: Twist) -> str | None:
    """The shifting wave's heading for ``twist`` (:data:`~hexotica.control.shift_plan.
    HEADINGS`; a zero twist: forward), or None for a turn or a twist between two headings."""
    if twist.wz != 0 or (twist.vx != 0 and twist.vy != 0):
        return None
    return ("backward" if twist.vx < 0 else "left" if twist.vy > 0
            else "right" if twist.vy < 0 else "forward")
