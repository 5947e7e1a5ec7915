r"""Posing the standing body: a rigid move of every foot on the ground, through DIRN, MOVE_LEG
and STOP_LEG only.

Theory of operation
-------------------
The **nominal stance** has every foot at its stroke centre ``c_i``
(:func:`~hexotica.control.body.stance_centre`, body frame, REP 103). A body pose
``(x, y, yaw)`` relative to it puts foot ``i``, which stays where it is on the ground, at

    f_i = Rot(-yaw) (c_i - (x, y))            (:func:`feet_for`; body frame)

The via points reach a foot on the ground only inside its stroke circle (radius ``R`` about
``c_i``, the stance via points turned by DIRN): the **workspace** of the body is every pose whose
feet stay within :attr:`PoseLimits.reach` of their centres, which is ``R`` less the slave's
in-position tolerance (a MOVE_LEG whose via point is that close stops by itself) and a
millimetre of margin (:data:`REACH_MARGIN`).

A move from pose ``P`` to ``T`` sends every foot along one straight segment from ``f_i(P)`` to
``f_i(T)``, all ending together (each at a speed in proportion to its length, the longest at
:data:`POSE_SPEED`): DIRN turns the lift-off point onto the foot's line (``../shared/REAIM.md``:
``lam`` of :func:`~hexotica.control.steer.ray_exit`), MOVE_LEG to it starts the foot, STOP_LEG
ends it when the segment is covered (at the tick whose half-period contains its end). A pure
translation is exactly rigid; a turn moves the feet on chords of their arcs, within
``|c| yaw^2 / 8`` of them (0.4 mm at the largest yaw of the packaged robot).

Before its first move after a walk (or at the start, when the feet hang above their centres),
the body **adopts the posing stance**: the feet step, one tripod at a time (the other three
stand), to their lift-off points at direction 0 (DIRN 0, MOVE_LEG to raised behind, then to
lift-off: every foot on the ground behind its centre, the body at pose ``(R, 0, 0)``). A foot
that already stands there (as a drain leaves a stance foot) is not stepped.

What the via points cannot do, and :func:`check_pose` refuses (ValueError saying so):

- **z up** (raise): no via point lies below the stance plane; a foot cannot push lower.
- **z down** (lower) and **roll/pitch**: a foot leaves the stance plane only toward a raised
  via point, which lies on the stroke circle 3 cm up: from the stroke centre the line climbs at
  45 degrees, so a lower moves the body sideways as much; no straight line above the stance
  plane is level, so the body could not be shifted once lowered, and a rigid tilt needs each
  foot at its own height on its own slope. Not built.

The master's model of the feet is open loop (each segment at its wire speed, for the time it
ran); the feet land on via points at each adoption, so the error does not outlast a walk.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from hexotica.control import body
from hexotica.control.description import LegId, Module, RobotDescription, Side
from hexotica.control.gait import (
    LIFT_OFF,
    RAISED_BEHIND,
    REPOSITION_SPEED,
    TOUCH_DOWN,
    GaitBase,
    LegTrack,
    foot_speed,
)
from hexotica.control.latch import display
from hexotica.control.steer import Segment, ray_exit
from hexotica.errors import HexoticaError
from hexotica.proto import Severity

Vec2 = tuple[float, float]

#: the reach is the stroke radius less the in-position tolerance and this much (m)
REACH_MARGIN = 0.002
#: the fastest foot of a body move (mm/s)
POSE_SPEED = 40.0
#: a foot steps to the posing stance this fast (mm/s)
STEP_SPEED = float(REPOSITION_SPEED)
#: a step (up or down) or a move may run this long past its plan before it fails (s)
STAGE_SLACK = 2.0
#: a foot whose segment is shorter than this (m) is not moved
STILL = 1e-4


@dataclass(frozen=True, slots=True)
class BodyPose:
    """Where the standing body is, relative to the nominal stance (REP 103): ``x`` forward,
    ``y`` left, ``z`` up (m), ``yaw`` counter-clockwise (rad)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    yaw: float = 0.0

    def __str__(self) -> str:
        return (f"x {self.x:+.3f} m  y {self.y:+.3f} m  z {self.z:+.3f} m  "
                f"yaw {math.degrees(self.yaw):+.1f} deg")


@dataclass(frozen=True, slots=True)
class PoseLimits:
    """The published envelope of :meth:`hexotica.Robot.pose_body` (SI units): each
    component's largest magnitude alone, and the combined rule (every foot within ``reach`` of
    its stroke centre). ``z``, ``roll`` and ``pitch`` are 0: refused (module docstring)."""

    x: float  # m
    y: float  # m
    yaw: float  # rad
    reach: float  # m
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0


class PoseTimeout(HexoticaError):
    """A posing stage did not finish in time (a foot never reported its via point)."""


class PoseFailed(HexoticaError):
    """A leg latched a STOP or FATAL error while the body moved over it: every foot was
    stopped where it was, and the body is not where it was asked."""


def feet_for(centres: Sequence[Vec2], x: float, y: float, yaw: float) -> list[Vec2]:
    """Where each foot stands (body frame) with the body at ``(x, y, yaw)`` over the nominal
    stance ``centres``: ``Rot(-yaw) (c - (x, y))``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return [(c * (cx - x) + s * (cy - y), -s * (cx - x) + c * (cy - y)) for cx, cy in centres]


def pose_of(centres: Sequence[Vec2], feet: Sequence[Vec2]) -> tuple[float, float, float]:
    """The body pose ``(x, y, yaw)`` whose :func:`feet_for` fits ``feet`` best (least squares:
    ``c_i = Rot(yaw) f_i + (x, y)``, the 2-D Procrustes fit)."""
    n = len(feet)
    fx, fy = sum(p[0] for p in feet) / n, sum(p[1] for p in feet) / n
    cx, cy = sum(p[0] for p in centres) / n, sum(p[1] for p in centres) / n
    dot = cross = 0.0
    for (ax, ay), (bx, by) in zip(feet, centres, strict=True):
        ax, ay, bx, by = ax - fx, ay - fy, bx - cx, by - cy
        dot += ax * bx + ay * by
        cross += ax * by - ay * bx
    yaw = math.atan2(cross, dot)
    c, s = math.cos(yaw), math.sin(yaw)
    return (cx - (c * fx - s * fy), cy - (s * fx + c * fy), yaw)


def limits_for(centres: Sequence[Vec2], radius: float, tolerance: float) -> PoseLimits:
    """The envelope of feet at ``centres`` with stroke circles of ``radius`` and a slave that
    stops within ``tolerance`` of a via point."""
    reach = radius - tolerance - REACH_MARGIN
    far = max(math.hypot(*c) for c in centres)
    return PoseLimits(reach, reach, 2.0 * math.asin(min(1.0, reach / (2.0 * far))), reach)


def check_pose(lim: PoseLimits, names: Sequence[str], centres: Sequence[Vec2], x: float,
               y: float, z: float, yaw: float, roll: float = 0.0, pitch: float = 0.0) -> None:
    """ValueError naming the bound of ``lim`` the pose passes (or the degree of freedom the
    via points cannot move: module docstring)."""
    for name, value in (("x", x), ("y", y), ("z", z), ("yaw", yaw), ("roll", roll),
                        ("pitch", pitch)):
        if not math.isfinite(value):
            raise ValueError(f"pose_body: {name} must be a finite number, got {value!r}")
    if z > 0.0:
        raise ValueError(f"z {z:g} m is refused: the body cannot be raised (no via point lies "
                         "below the stance plane; Robot.pose_limits.z = 0)")
    if z < 0.0:
        raise ValueError(f"z {z:g} m is refused: the body cannot be lowered (a foot leaves the "
                         "stance plane only toward a raised via point, 45 degrees sideways; "
                         "Robot.pose_limits.z = 0)")
    for name, value in (("roll", roll), ("pitch", pitch)):
        if value != 0.0:
            raise ValueError(f"{name} {value:g} rad is refused: tilting the body needs the feet "
                             f"at different heights, which the via points do not reach "
                             f"(Robot.pose_limits.{name} = 0)")
    for name, value, top, unit in (("x", x, lim.x, "m"), ("y", y, lim.y, "m"),
                                   ("yaw", yaw, lim.yaw, "rad")):
        if abs(value) > top + 1e-12:
            raise ValueError(f"{name} {value:g} {unit} is outside the body's reach "
                             f"({-top:.3f}..{top:.3f} {unit}, Robot.pose_limits.{name})")
    feet = feet_for(centres, x, y, yaw)
    worst = max(range(len(feet)), key=lambda i: math.dist(feet[i], centres[i]))
    off = math.dist(feet[worst], centres[worst])
    if off > lim.reach + 1e-12:
        raise ValueError(f"pose (x {x:g} m, y {y:g} m, yaw {yaw:g} rad) puts {names[worst]}'s "
                         f"foot {off * 1000:.1f} mm from its stroke centre, outside the body's "
                         f"reach (Robot.pose_limits.reach = {lim.reach * 1000:.0f} mm)")


class Posing:
    """The body's posing over the legs ``ids`` (in the gait's track order) of ``desc``; see
    the module docstring. The driver calls :meth:`aim` with each target, :meth:`step` once a
    gait tick until it returns True (every foot down, the body at the target, or where a
    :meth:`halt` left it), and :meth:`forget` when a walk moves the feet."""

    def __init__(self, desc: RobotDescription, ids: Sequence[LegId], *, rate: float) -> None:
        self.desc = desc
        self.ids = list(ids)
        self.names = [f"{i.module.value} {i.side.value}" for i in self.ids]
        self.centres: list[Vec2] = [body.stance_centre(desc, i)[:2] for i in self.ids]
        p = desc.leg.via_points
        self.radius = 0.5 * math.dist(p[TOUCH_DOWN][:2], p[LIFT_OFF][:2])
        self.limits = limits_for(self.centres, self.radius, desc.leg.in_position_tolerance)
        self.tick_s = 1.0 / rate
        #: the tripods, stepped one at a time (track indices)
        self.groups = [[k for k, i in enumerate(self.ids) if (i.module is Module.MID)
                        != (i.side is side)] for side in (Side.RIGHT, Side.LEFT)]
        #: the feet (body frame) and the body's pose while the posing stance holds, else None
        self.feet: list[Vec2] | None = None
        self.pose: BodyPose | None = None
        #: where each foot stands when not at the via point its track reports (for the
        #: steering: ``Steering.rest``)
        self.rest: list[Vec2 | None] = [None] * len(self.ids)
        self.target = BodyPose()
        self._stage = "idle"
        self._todo: list[list[int]] = []
        self._deadline = math.inf
        self._started = 0.0
        self._moving: dict[int, Segment] = {}
        self._replan = False
        self._halting = False
        self._watched = 0  # the moving legs' status, one a tick, round robin
        self._moved: set[int] = set()  # the legs the move under way moves
        #: counters: feet stepped to the posing stance, body moves sent
        self.stepped = 0
        self.moves = 0

    @property
    def bound(self) -> float:
        """The longest a pose can take before a stage fails (s): two tripods' steps and the
        longest move, each with :data:`STAGE_SLACK`."""
        step = (math.hypot(2 * self.radius, 0.03) + 0.03) / (STEP_SPEED / 1000.0) + STAGE_SLACK
        move = (self.radius + self.limits.reach * 1.5) / (POSE_SPEED / 1000.0) + STAGE_SLACK
        return 2 * step + move

    def current(self, now: float) -> BodyPose | None:
        """The body's pose at loop time ``now`` (mid-move: from the feet's segments), or None
        before the posing stance holds."""
        if self.feet is None:
            return None
        # from the feet (those moving on their segments): between the last STOP_LEG and the
        # end of the move (the legs' status asked) the pose is already the new one
        feet = [s.at(now) if (s := self._moving.get(k)) is not None else f
                for k, f in enumerate(self.feet)]
        x, y, yaw = pose_of(self.centres, feet)
        return BodyPose(x, y, 0.0, yaw)

    def check(self, x: float, y: float, z: float, yaw: float, roll: float = 0.0,
              pitch: float = 0.0) -> None:
        """ValueError naming the bound the pose passes (:func:`check_pose`)."""
        check_pose(self.limits, self.names, self.centres, x, y, z, yaw, roll, pitch)

    def forget(self) -> None:
        """The feet have moved (a walk, a leg lifted): the next pose adopts the stance anew."""
        self.feet = self.pose = None
        self.rest = [None] * len(self.ids)

    def aim(self, target: BodyPose, tracks: Sequence[LegTrack],
            rest: Sequence[Vec2 | None]) -> None:
        """Pose the body at ``target`` from the next :meth:`step` on (a pose under way is
        re-aimed from where its feet are). ``tracks`` and ``rest`` (the steering's) say where
        the feet stand when the posing stance does not hold yet."""
        self.target = target
        self._halting = False
        if self._stage != "idle":
            self._replan = True
            return
        self._deadline = math.inf
        if self.feet is None:
            self.rest = list(rest)
            def placed(t: LegTrack) -> bool:
                return (t.reached and t.reported == LIFT_OFF and t.via == LIFT_OFF
                        and abs(t.alpha_sent) < 2e-4 and rest[t.index] is None)

            self._todo = [[k for k in g if not placed(tracks[k])] for g in self.groups]
            self._todo = [g for g in self._todo if g]
            self._stage = "lift"
        else:
            self._stage = "plan"

    def halt(self) -> None:
        """End the pose under way at the next step: moving feet stop where they are, a tripod
        in the air lands first."""
        if self._stage != "idle":
            self._halting = True

    async def step(self, gait: GaitBase) -> bool:
        """One gait tick of the pose (module docstring); True once it is done. Raises
        :class:`PoseTimeout` if a stage overruns."""
        now = gait.now()
        tracks = gait.tracks
        if self._stage == "lift":
            if not self._todo:
                self._adopted()
                return await self.step(gait)
            if self._halting:
                return self._finish()
            group = self._todo[0]
            for k in group:
                t = tracks[k]
                if t.alpha_sent != 0.0:
                    await t.leg.dirn(0.0)
                    t.alpha_sent = 0.0
                await self._move(gait, t, RAISED_BEHIND, STEP_SPEED, 0.0)
                self.rest[k] = None
            self._stage = "rising"
            self._deadline = gait.now() + self._step_time(3 * self.radius) + STAGE_SLACK
            return False
        if self._stage in ("rising", "landing"):
            group = self._todo[0]
            if not await gait.group_in_position([tracks[k] for k in group]):
                self._check_deadline(gait, group)
                return False
            if self._stage == "rising":
                for k in group:
                    await self._move(gait, tracks[k], LIFT_OFF, STEP_SPEED, 0.0)
                self._stage = "landing"
                self._deadline = gait.now() + self._step_time(0.03) + STAGE_SLACK
                return False
            self.stepped += len(group)
            self._todo.pop(0)
            self._stage = "lift"
            return await self.step(gait) if not self._halting else self._finish()
        if self._stage == "plan":
            if self._halting:
                return self._finish()
            await self._plan(gait)
            if not self._moving:
                return self._done()
            self._stage = "move"
            return False
        if self._stage == "move":
            if self._halting or self._replan:
                for k in list(self._moving):
                    await self._stop(gait, tracks[k], self._moving[k].at(now))
                self._replan = False
                if self._halting:
                    return self._done()
                self._stage = "plan"
                return await self.step(gait)
            due = now + 0.5 * self.tick_s
            for k, seg in list(self._moving.items()):
                if seg.t_end <= due:
                    # the plan's end: the foot is within half a tick's travel of it
                    await self._stop(gait, tracks[k], seg.at(math.inf))
            if self._moving:
                if now > self._deadline:
                    raise PoseTimeout(f"the body's move to {self.target} overran its "
                                      f"{self._deadline - self._started:.1f} s")
                moving = sorted(self._moving)
                self._watched += 1
                await self._check(gait, [moving[self._watched % len(moving)]], now)
                return False
            # every foot stopped: each leg moved says it has no error (else the body is not
            # where the model puts it)
            await self._check(gait, sorted(self._moved), now)
            return self._done()
        return True

    # -- the stages --------------------------------------------------------------------------

    def _adopted(self) -> None:
        """Every foot stands at its lift-off point, direction 0: the posing stance."""
        self.feet = [(c[0] - self.radius, c[1]) for c in self.centres]
        self._set_pose()
        self._stage = "plan"
        self._replan = False

    def _set_pose(self) -> None:
        assert self.feet is not None
        x, y, yaw = pose_of(self.centres, self.feet)
        self.pose = BodyPose(x, y, 0.0, yaw)

    def _finish(self) -> bool:
        """Halted before the posing stance held: the feet stand where their tracks say."""
        self._stage = "idle"
        self._halting = self._replan = False
        return True

    def _done(self) -> bool:
        self._set_pose()
        self._stage = "idle"
        self._halting = self._replan = False
        return True

    async def _plan(self, gait: GaitBase) -> None:
        """Every foot on its segment to the target (module docstring)."""
        assert self.feet is not None
        goal = feet_for(self.centres, self.target.x, self.target.y, self.target.yaw)
        dists = [math.dist(f, g) for f, g in zip(self.feet, goal, strict=True)]
        longest = max(dists)
        if longest < STILL:
            return
        self.moves += 1
        self._started = gait.now()
        self._moved = {k for k, d in enumerate(dists) if d >= STILL}
        for k, (f, g, dist) in enumerate(zip(self.feet, goal, dists, strict=True)):
            if dist < STILL:
                continue
            t = gait.tracks[k]
            u = ((g[0] - f[0]) / dist, (g[1] - f[1]) / dist)
            c = self.centres[k]
            q = (f[0] - c[0], f[1] - c[1])
            lam = ray_exit(q, u, self.radius)
            ex, ey = q[0] + lam * u[0], q[1] + lam * u[1]
            alpha = math.atan2(-ey, -ex)
            if abs(body.wrap(alpha - t.alpha_sent)) > 2e-4:
                await t.leg.dirn(alpha)
                t.alpha_sent = alpha
            wire = foot_speed(POSE_SPEED * dist / longest)
            await self._move(gait, t, LIFT_OFF, wire, math.atan2(-u[1], -u[0]))
            self._moving[k] = Segment(f, u, wire / 1000.0, gait.now(), dist)
        self._deadline = max(s.t_end for s in self._moving.values()) + STAGE_SLACK

    async def _move(self, gait: GaitBase, t: LegTrack, via: int, speed: float,
                    heading: float) -> None:
        """MOVE_LEG, on the track and in the gait log (``heading``: the body's direction of
        travel over the foot, for the odometer)."""
        wire = foot_speed(speed)
        await t.leg.move(via, wire)
        t.via, t.speed, t.reached = via, wire, False
        t.sent_at = gait.now()
        gait.log.add(t.sent_at, t.index, "move", via, wire, heading)

    async def _stop(self, gait: GaitBase, t: LegTrack, at: Vec2) -> None:
        """STOP_LEG: the foot stands at ``at`` (the model), done, at lift-off as the gaits see
        it."""
        await t.leg.stop()
        now = gait.now()
        assert self.feet is not None
        self.feet[t.index] = at
        self.rest[t.index] = at
        t.reached, t.reported, t.reported_at = True, LIFT_OFF, now
        gait.log.add(now, t.index, "reached", LIFT_OFF)
        del self._moving[t.index]

    async def _check(self, gait: GaitBase, legs: Sequence[int], now: float) -> None:
        """SND_STATUS to ``legs``: one stopped by a STOP or FATAL error ends the pose (every
        foot still moving is stopped where it is) and raises :class:`PoseFailed`."""
        for k in legs:
            st = await gait.tracks[k].leg.status()
            if st.error.severity in (Severity.STOP, Severity.FATAL):
                for j in list(self._moving):
                    await self._stop(gait, gait.tracks[j], self._moving[j].at(now))
                self._stage = "idle"
                self._halting = self._replan = False
                raise PoseFailed(f"posing: {self.names[k]} latched {display(st.error)} while "
                                 "the body moved over it; every foot stopped where it was")

    def _step_time(self, path: float) -> float:
        return path / (STEP_SPEED / 1000.0)

    def _check_deadline(self, gait: GaitBase, group: Sequence[int]) -> None:
        if gait.now() > self._deadline:
            late = ", ".join(self.names[k] for k in group if not gait.tracks[k].reached)
            raise PoseTimeout(f"posing: {late} did not reach via {gait.tracks[group[0]].via} "
                              "in time")
