"""What the tripod and ripple gaits share: remote legs as proxies, per-leg bookkeeping, the log.

Theory of operation
-------------------
A gait runs on the master and sees the legs only through proxies with the LEG_INFO.LIB surface
(:class:`LegProxy`: ``move``, ``stop``, ``in_position``, ...; the real ones are
:class:`~hexotica.control.leg_info.LegInfo`); it knows nothing of the bus. Its handler is one
coroutine *step* that the master's main loop calls again and again (a
:class:`~hexotica.runtime.FixedRateTask`, 50 Hz by default). A step never waits for
a leg: it sends the moves that are due, asks the legs it is waiting for whether they are in
position (``leg_info_chk_pos``, which also re-sends a move a crashed slave forgot), and returns.
Each proxy call is bounded by the master's reply deadline and retries, so a step is bounded too.
A leg that reports a STOP error (``LegErrorLatched``) is resumed with a fresh move, which clears
it, and the fault is kept in ``faults``; anything else a proxy raises (a NAK, an unreachable
slave, a FATAL error) ends the step and is the master's to handle.

Each leg has a :class:`LegTrack`: the via point it was last sent, and whether (and when) it
reported being there; a new via point is only ever sent to a leg that reported the last one.
Both gaits are sequences of *phases* (their tables are in :mod:`~hexotica.control.tripod` and
:mod:`~hexotica.control.ripple`); a phase ends when every leg it waits for has reported the last
via point of its part of the phase. A phase that takes longer than ``step_timeout`` (loop time)
raises :class:`StepTimeout` naming each late leg, the via point it was sent and for how long:
the master decides what to do (the walk stops the robot and says so).

Polling follows the seed's ``tripod_chk_pos``: a group of legs is asked in order and the check
stops at the first leg that is not in position; a leg that has reported in position is not asked
again until it is sent a new via point. So a step costs at most one unanswered poll per group
plus the legs that just arrived, which keeps the bus well below saturation at 50 Hz.

Every command and every report is written to a :class:`GaitLog` with the loop time: the gait
diagram, the odometry and the tests read it, never the slaves.

Steering (ours; the 1997 robot walked one direction at one speed): each :class:`LegTrack` has
its own direction of travel ``alpha`` and stance-speed ``scale``, which the Robot sets from a
body velocity (:mod:`hexotica.node.robot`). A gait with a :attr:`GaitBase.steer` hands every
move to it (:mod:`hexotica.control.steer`: stance feet re-aimed mid-stroke, the Robot's way);
without one, they take effect at the leg's next via point and never mid-move: a new direction
is sent (DIRN to that leg alone) just before the leg lifts off for its swing, or before its very
first move, so that the whole swing and the following stance stroke run in the new direction;
a new scale applies to the next stance stroke.

Changing gaits while walking (:meth:`GaitBase.drain_step`, :meth:`GaitBase.adopt`): the old
gait stops lifting legs; every leg in the air finishes its swing down to touch-down and every
stance stroke finishes at lift-off, so that every foot is on the ground. The new gait then takes
over the legs where they stand and walks them to its own start-up positions, a leg in the air
at a time (a leg that only has to push does so on the ground), and goes on from there.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

from hexotica.control.description import Module, Side

# the via points' names, re-exported for the gaits
from hexotica.control.gait_log import LIFT_OFF as LIFT_OFF
from hexotica.control.gait_log import RAISED_AHEAD as RAISED_AHEAD
from hexotica.control.gait_log import RAISED_BEHIND as RAISED_BEHIND
from hexotica.control.gait_log import TOUCH_DOWN as TOUCH_DOWN
from hexotica.control.gait_log import GaitLog
from hexotica.control.leg_info import LegErrorLatched
from hexotica.errors import HexoticaError
from hexotica.proto import MAX_SPEED, ErrorRecord, Severity, SndStatus

#: the least speed (mm/s) of a foot in the air while a new gait walks the legs to its start-up
#: positions (an unloaded leg; faster than a slow gait's own swing, so a change does not drag)
REPOSITION_SPEED = 120


Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Paths:
    """Lengths (m) of the foot's paths between the via points, which set the speed ratios."""

    stance: float = 0.06  # 0 -> 1
    lift: float = 0.03  # 1 -> 2
    forward: float = 0.06  # 2 -> 3
    lower: float = 0.03  # 3 -> 0

    @classmethod
    def of(cls, via_points: Sequence[Vec3]) -> Paths:
        """The paths of four via points (the robot description's ``leg.via_points``)."""
        p = via_points
        return cls(math.dist(p[0], p[1]), math.dist(p[1], p[2]), math.dist(p[2], p[3]),
                   math.dist(p[3], p[0]))

    @property
    def swing(self) -> float:
        return self.lift + self.forward + self.lower


def foot_speed(mm_s: float) -> int:
    """A foot speed for the wire: whole mm/s, 1..255."""
    return max(1, min(MAX_SPEED, round(mm_s)))


class LegProxy(Protocol):
    """The master's view of one remote leg (LEG_INFO.LIB's ``leg_info``)."""

    @property
    def side(self) -> Side: ...

    @property
    def module(self) -> Module: ...

    async def move(self, via: int, speed: int) -> None: ...

    async def dirn(self, alpha: float) -> None: ...

    async def start(self, speed: int) -> None: ...

    async def stop(self) -> None: ...

    async def status(self) -> SndStatus: ...

    async def in_position(self) -> bool: ...

    async def resume(self) -> None: ...


class Steer(Protocol):
    """What aims a steered gait's moves (:class:`hexotica.control.steer.Steering`; declared
    here so that the gaits need not import the steering, which imports them)."""

    async def send(self, gait: GaitBase, track: LegTrack, via: int, speed: float) -> None: ...


class StepTimeout(HexoticaError):
    """A gait phase did not finish in time; ``late`` holds (leg name, via point, seconds)."""

    def __init__(self, gait: str, phase: int, late: Sequence[tuple[str, int, float]]) -> None:
        self.gait = gait
        self.phase = phase
        self.late = list(late)
        legs = ", ".join(f"{name} (via {via}, {secs:.2f} s)" for name, via, secs in self.late)
        super().__init__(f"{gait}: phase {phase} timed out; late: {legs}")


def leg_name(leg: LegProxy) -> str:
    """``"FRONT RIGHT"``: how the log and the messages name a leg."""
    return f"{leg.module.value} {leg.side.value}"


class LegTrack:
    """A gait's bookkeeping for one leg: the via point last sent, and whether and when the leg
    reported being there."""

    __slots__ = ("alpha", "alpha_sent", "enabled", "index", "leg", "name", "reached", "reported",
                 "reported_at", "scale", "sent_at", "speed", "via")

    def __init__(self, index: int, leg: LegProxy) -> None:
        self.index = index
        self.leg = leg
        self.name = leg_name(leg)
        self.via: int | None = None  # the via point last sent (None: none yet)
        self.speed = 0
        self.reached = True  # nothing outstanding
        self.sent_at = 0.0
        self.reported: int | None = None  # the via point it last reported being at
        self.reported_at = -math.inf
        #: the direction of travel to walk in (rad) and the one last sent (DIRN); the slaves
        #: start at 0 (seed ``leg_init``)
        self.alpha = 0.0
        self.alpha_sent = 0.0
        #: this leg's stance speed relative to the gait's (a turn pushes outer feet faster)
        self.scale = 1.0
        #: False for a leg taken out of service (lifted; the gait leaves it alone)
        self.enabled = True

    def take_state(self, other: LegTrack) -> None:
        """Take over ``other``'s bookkeeping (the same leg, tracked by the gait before)."""
        self.via, self.speed, self.reached = other.via, other.speed, other.reached
        self.sent_at, self.reported = other.sent_at, other.reported
        self.reported_at = other.reported_at
        self.alpha, self.alpha_sent, self.scale = other.alpha, other.alpha_sent, other.scale
        self.enabled = other.enabled

    @property
    def on_ground(self) -> bool:
        """Standing at touch-down or lift-off, or pushing between them (as last reported)."""
        if self.reported not in (TOUCH_DOWN, LIFT_OFF):
            return False
        return self.reached or self.via in (TOUCH_DOWN, LIFT_OFF)

    @property
    def done(self) -> bool:
        """Reported being at the last via point it was sent."""
        return self.reached


class GaitBase:
    """The machinery of a gait over ``legs``; :mod:`tripod` and :mod:`ripple` add the tables."""

    #: the gait's name, for messages and the summary
    name = "gait"
    #: phases in one full cycle
    phases_per_cycle = 1
    #: how long one phase should take at the commanded speeds, seconds (the gaits set it)
    nominal_phase = 0.0

    #: the default ``step_timeout``: this many nominal phases (at least 2 s)
    timeout_phases = 4.0
    #: whether the master's steering aims the gait's moves (a gait that moves its stance feet
    #: itself, :class:`hexotica.control.shift.ShiftWave`, says no)
    steered = True

    def __init__(self, legs: Sequence[LegProxy], speed: float, *, paths: Paths | None = None,
                 step_timeout: float | None = None) -> None:
        self.paths = paths or Paths()
        self._fixed_timeout = step_timeout
        self.set_speed(speed)
        self.tracks = [LegTrack(i, leg) for i, leg in enumerate(legs)]
        self.log = GaitLog([t.name for t in self.tracks])
        #: handler calls so far, phases completed (the start-up phase excluded)
        self.calls = 0
        self.steps = 0
        #: STOP errors the legs reported, and were resumed from: (time, leg name, record)
        self.faults: list[tuple[float, str, ErrorRecord]] = []
        self._phase_started: float | None = None
        #: while taking over legs from another gait: each leg's path to this gait's start
        self._reposition: dict[int, list[int]] | None = None
        #: the master's steering, which aims every move when set (:mod:`hexotica.control.steer`)
        self.steer: Steer | None = None

    # -- what each gait provides ---------------------------------------------------------------

    async def handler(self) -> None:
        """One call of the gait's own handler (``tripod_handler``, ...)."""
        raise NotImplementedError

    def start_positions(self) -> dict[int, int]:
        """The via point each leg (by track index) stands at when the start-up is done."""
        raise NotImplementedError

    def started(self) -> None:
        """Set the gait's state as if its start-up phase had just been sent: every leg at
        :meth:`start_positions` (used after :meth:`adopt`)."""
        raise NotImplementedError

    def tune(self, speed: float) -> None:
        """Set the gait's speeds for stance speed ``speed`` (mm/s): ``stance_speed``,
        ``air_speed``, ``speed_ratio``, ``nominal_phase`` and the gait's own."""
        raise NotImplementedError

    def set_speed(self, speed: float) -> None:
        """Walk at stance speed ``speed`` (mm/s) from each leg's next move on; the phase's
        timeout follows (unless one was fixed)."""
        if not speed > 0:
            raise ValueError(f"speed must be positive, got {speed}")
        self.tune(speed)
        self.step_timeout = self._fixed_timeout or max(
            2.0, self.timeout_phases * self.nominal_phase)
        if not self.step_timeout > 0:
            raise ValueError(f"step_timeout must be positive, got {self.step_timeout}")

    #: the stance speed (mm/s) the gait walks at, its swing speed for a whole swing
    stance_speed = 0
    air_speed = 0
    #: how much faster than the stance its fastest foot in the air moves
    speed_ratio = 1.0

    @property
    def max_speed(self) -> float:
        """The fastest stance (mm/s) at which the gait's swing stays within the wire's
        255 mm/s: a faster command walks at this speed."""
        return MAX_SPEED / self.speed_ratio

    # -- the handler call ------------------------------------------------------------------------

    async def step(self) -> None:
        """One call of the master's main loop: the gait's handler, or while taking over legs
        from another gait, one step of walking them to this gait's start-up positions."""
        if self._reposition is None:
            await self.handler()
            return
        self.calls += 1
        if await self._reposition_step():
            self._reposition = None
            self.started()

    def hurry(self, direct: bool = False) -> None:
        """The stance strokes of this phase have ended early (the steering found no rigid
        motion left to them): a gait that can, brings its legs in the air down at once;
        ``direct``: a leg still on its way up may come straight down (it lands about where it
        lifted off)."""

    def restep(self) -> None:
        """The legs on their way down from raised ahead would land where the new twist leaves
        them no stroke: a gait that can, sends them back up to raised ahead (the steering aims
        it anew) and down again, at a hurried swing's speed."""

    def come_down(self) -> None:
        """The legs sent back up (:meth:`restep`) have risen enough to come straight down to
        their new touch-down points: a gait that can, sends them there now."""

    @property
    def cycles(self) -> int:
        """Full gait cycles completed."""
        return self.steps // self.phases_per_cycle

    def track(self, module: Module, side: Side) -> LegTrack:
        """The track of the leg at (module, side); KeyError if there is none."""
        for t in self.tracks:
            if t.leg.module is module and t.leg.side is side:
                return t
        raise KeyError(f"no {module.value} {side.value} leg among the gait's legs")

    @staticmethod
    def now() -> float:
        return asyncio.get_running_loop().time()

    async def send(self, track: LegTrack, via: int, speed: float) -> None:
        """Send ``track``'s leg to ``via`` at ``speed`` mm/s now (``leg_info_move``).

        A stance stroke (to lift-off from a reported touch-down) runs at ``speed`` times the
        leg's ``scale``. The leg's new direction of travel, if it has one, is sent first when
        the move leaves the ground (lift-off to raised behind, or touch-down straight up) or is
        the leg's first: never while the foot pushes. A steered gait hands the move to its
        :attr:`steer` instead (:meth:`hexotica.control.steer.Steering.send`).
        """
        if self.steer is not None:
            await self.steer.send(self, track, via, speed)
            return
        if track.alpha_sent != track.alpha and (
            track.via is None
            or (via in (RAISED_BEHIND, RAISED_AHEAD) and track.reported in (TOUCH_DOWN, LIFT_OFF))
        ):
            await track.leg.dirn(track.alpha)
            track.alpha_sent = track.alpha
        if via == LIFT_OFF and track.reported == TOUCH_DOWN:
            speed *= track.scale
        wire_speed = foot_speed(speed)
        await track.leg.move(via, wire_speed)
        track.via, track.speed, track.reached = via, wire_speed, False
        track.sent_at = self.now()
        self.log.add(track.sent_at, track.index, "move", via, wire_speed, track.alpha_sent)

    async def poll(self, track: LegTrack) -> bool:
        """Ask a travelling leg whether it is in position (``leg_info_chk_pos``: the proxy
        re-sends the move if the slave forgot it); log the arrival. True if it has arrived (a
        leg out of service is never asked)."""
        if track.reached or not track.enabled:
            return True
        try:
            arrived = await track.leg.in_position()
        except LegErrorLatched as exc:
            if exc.severity is not Severity.STOP:
                raise
            # The leg stopped on a STOP error, which this very status reported: a fresh move
            # clears it (PROTOCOL.md section 4). If the fault persists the phase times out.
            self.faults.append((self.now(), track.name, exc.error))
            await track.leg.resume()
            return False
        if not arrived:
            return False
        via = track.via if track.via is not None else 0
        track.reached, track.reported, track.reported_at = True, via, self.now()
        self.log.add(track.reported_at, track.index, "reached", via)
        return True

    async def group_in_position(self, group: Sequence[LegTrack]) -> bool:
        """Whether every leg of ``group`` is in position (seed ``tripod_chk_pos``): asks the
        legs still travelling, in order, and stops at the first that is not there."""
        for track in group:
            if not await self.poll(track):
                return False
        return True

    def begin_phase(self) -> None:
        self._phase_started = self.now()

    async def check_timeout(self, waiting: Iterable[LegTrack], phase: int) -> None:
        """Raise :class:`StepTimeout` if the phase has run longer than ``step_timeout``; every
        leg still awaited is asked once more first, so only legs really not there are named."""
        if self._phase_started is None:
            return
        # a leg told to push slower than the gait's speed (a turn) takes that much longer
        slowest = min((t.scale for t in self.tracks if t.enabled), default=1.0)
        if self.now() - self._phase_started <= self.step_timeout / min(1.0, slowest):
            return
        late = []
        for t in waiting:
            if not t.done and not await self.poll(t):
                late.append((t.name, t.via if t.via is not None else -1, self.now() - t.sent_at))
        if late:
            raise StepTimeout(self.name, phase, late)

    async def stop(self) -> None:
        """Stop every leg (``leg_info_stop``)."""
        for t in self.tracks:
            if not t.enabled:
                continue
            await t.leg.stop()
            t.reached = True

    # -- changing gaits --------------------------------------------------------------------------

    async def drain_step(self) -> bool:
        """One step of bringing every foot to the ground (to stop, or before another gait takes
        over): no leg is lifted any more, a leg in the air goes on to touch-down, a stance
        stroke runs to its end. True once every leg stands at touch-down or lift-off, or has
        not been moved yet."""
        self.calls += 1
        done = True
        for t in self.tracks:
            if not t.enabled:
                continue
            if not t.reached and not await self.poll(t):
                done = False
                continue
            if t.via == RAISED_BEHIND:
                await self.send(t, RAISED_AHEAD, self.air_speed)
                done = False
            elif t.via == RAISED_AHEAD:
                await self.send(t, TOUCH_DOWN, self.air_speed)
                done = False
            # a leg never sent anywhere (via None) stands where it was placed: nothing to wait for
        return done

    def adopt(self, tracks: Sequence[LegTrack]) -> None:
        """Take over legs that another gait walked and brought to the ground
        (:meth:`drain_step`); the next :meth:`step` calls walk them to this gait's start-up
        positions (the module docstring), then the gait goes on as after its start-up."""
        for mine, theirs in zip(self.tracks, tracks, strict=True):
            mine.take_state(theirs)
        start = self.start_positions()
        self._reposition = {
            t.index: _path(t.reported, start[t.index]) for t in self.tracks if t.enabled
        }
        self.begin_phase()

    @property
    def reposition_plan(self) -> dict[int, list[int]] | None:
        """While taking over legs (:meth:`adopt`): each leg's via points still to go to this
        gait's start-up positions (by track index; a caller may route a leg otherwise), else
        None."""
        return self._reposition

    async def _reposition_step(self) -> bool:
        plan = self._reposition
        assert plan is not None
        legs = [self.tracks[i] for i in plan]
        for t in legs:
            if not t.reached:
                await self.poll(t)

        def airborne(t: LegTrack) -> bool:
            return t.reported in (RAISED_BEHIND, RAISED_AHEAD) or (
                not t.reached and t.via in (RAISED_BEHIND, RAISED_AHEAD))

        flying = next((t for t in legs if airborne(t)), None)
        for t in legs:
            path = plan[t.index]
            if not path or not t.reached:
                continue
            via = path[0]
            air = via in (RAISED_BEHIND, RAISED_AHEAD) or t.reported in (RAISED_BEHIND,
                                                                          RAISED_AHEAD)
            if air and flying is not None and flying is not t:
                continue  # one leg in the air at a time
            path.pop(0)
            ground = via == LIFT_OFF and t.reported == TOUCH_DOWN
            await self.send(t, via, self.stance_speed if ground
                            else max(self.air_speed, REPOSITION_SPEED))
            if air:
                flying = t
        return all(not plan[t.index] and t.reached for t in legs)


#: how a foot standing at one via point gets to another: on the ground only forward (the
#: stance push 0 -> 1), otherwise through the air (lift behind, raised ahead)
_PATHS: dict[tuple[int, int], list[int]] = {
    (TOUCH_DOWN, TOUCH_DOWN): [],
    (LIFT_OFF, LIFT_OFF): [],
    (TOUCH_DOWN, LIFT_OFF): [LIFT_OFF],
    (LIFT_OFF, TOUCH_DOWN): [RAISED_BEHIND, RAISED_AHEAD, TOUCH_DOWN],
    (TOUCH_DOWN, RAISED_AHEAD): [RAISED_AHEAD],
    (LIFT_OFF, RAISED_AHEAD): [RAISED_BEHIND, RAISED_AHEAD],
    (TOUCH_DOWN, RAISED_BEHIND): [RAISED_AHEAD, RAISED_BEHIND],
    (LIFT_OFF, RAISED_BEHIND): [RAISED_BEHIND],
}


def _path(at: int | None, to: int) -> list[int]:
    if at is None:
        return [to]
    return list(_PATHS.get((at, to), [to]))
