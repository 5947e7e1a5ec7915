r"""The body frame (ROS REP 103) and how each leg's own frame sits in it.

Theory of operation
-------------------
Everything public (the Robot's pose and velocity commands, telemetry, recordings, the URDF)
uses the body frame of REP 103: origin at the body's centre, **x forward, y left, z up**,
angles counter-clockwise seen from above. The legs keep the frame they always had
(:mod:`hexotica.control.kinematics`): origin on the hip axis, x outward from the body, y
forward, z up; a left leg's frame is the mirror image of a right leg's::

                 x (forward)
                 ^
       FRONT  L  |  R            a right leg:  x_leg = -y_body   y_leg = x_body
          o------+------o        a left leg:   x_leg = +y_body   y_leg = x_body
                 |                              (both: z_leg = z_body, origin at the hip)
     y <- MID o--+--o
                 |
          o------+------o
       REAR   L     R

The hips are at the corners and the middle of the long sides of the body's rectangle
(``body.length`` by ``body.width`` in the robot description): FRONT at x = +length/2, MID at 0,
REAR at -length/2, LEFT at y = +width/2, RIGHT at -width/2. The 1997 document's own geometry is
lost; this is the project's choice (docs/control.md).

A direction of travel ``alpha`` (DIRN) is the same angle in both frames' terms: counter-clockwise
from forward, seen from above; the slave turns a left leg's via points by ``-alpha`` in its
mirrored frame (:meth:`hexotica.control.leg.Leg.adjust_via_points`), which is ``+alpha`` here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from hexotica.control.description import LegId, Module, RobotDescription, Side
from hexotica.control.kinematics import Vec3
from hexotica.proto import MAX_SPEED

_X_OF_MODULE = {Module.FRONT: 0.5, Module.MID: 0.0, Module.REAR: -0.5}


def hip(desc: RobotDescription, ident: LegId) -> Vec3:
    """The hip (coxa axis) of leg ``ident`` in the body frame, metres."""
    x = _X_OF_MODULE[ident.module] * desc.body_length
    y = 0.5 * desc.body_width * (1.0 if ident.side is Side.LEFT else -1.0)
    return (x, y, 0.0)


def to_body(desc: RobotDescription, ident: LegId, p: Sequence[float]) -> Vec3:
    """A point ``p`` of leg ``ident``'s frame in the body frame."""
    hx, hy, hz = hip(desc, ident)
    side = 1.0 if ident.side is Side.LEFT else -1.0
    return (hx + p[1], hy + side * p[0], hz + p[2])


def to_leg(desc: RobotDescription, ident: LegId, p: Sequence[float]) -> Vec3:
    """A point ``p`` of the body frame in leg ``ident``'s frame (inverse of :func:`to_body`)."""
    hx, hy, hz = hip(desc, ident)
    side = 1.0 if ident.side is Side.LEFT else -1.0
    return (side * (p[1] - hy), p[0] - hx, p[2] - hz)


def stance_centre(desc: RobotDescription, ident: LegId) -> Vec3:
    """Where leg ``ident``'s foot stands on average: the centre of its via points (the point
    DIRN turns them about), in the body frame."""
    pts = desc.leg.via_points
    n = len(pts)
    mean = (sum(p[0] for p in pts) / n, sum(p[1] for p in pts) / n, sum(p[2] for p in pts) / n)
    return to_body(desc, ident, mean)


def via_point(desc: RobotDescription, ident: LegId, via: int, alpha: float) -> Vec3:
    """Via point ``via`` of leg ``ident`` turned for direction of travel ``alpha`` (as the slave
    turns it, :meth:`~hexotica.control.leg.Leg.adjust_via_points`), in the body frame."""
    pts = desc.leg.via_points
    n = len(pts)
    ox, oy = sum(p[0] for p in pts) / n, sum(p[1] for p in pts) / n
    a = alpha if ident.side is Side.RIGHT else -alpha
    c, s = math.cos(a), math.sin(a)
    x, y, z = pts[via]
    turned = (ox + c * (x - ox) - s * (y - oy), oy + s * (x - ox) + c * (y - oy), z)
    return to_body(desc, ident, turned)


def wrap(angle: float) -> float:
    """``angle`` wrapped into [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, slots=True)
class Pose:
    """Where the body is in the frame it started in: ``x`` forward, ``y`` left (m),
    ``heading`` counter-clockwise (rad, in [-pi, pi))."""

    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0

    def __str__(self) -> str:
        return (f"Pose(x={self.x:+.4f} m, y={self.y:+.4f} m, "
                f"heading={math.degrees(self.heading):+.2f} deg)")


@dataclass(frozen=True, slots=True)
class Twist:
    """A body velocity: ``vx`` forward, ``vy`` left (m/s), ``wz`` counter-clockwise (rad/s)."""

    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0

    @property
    def is_zero(self) -> bool:
        return self.vx == 0.0 and self.vy == 0.0 and self.wz == 0.0


#: the slowest a leg pushes, relative to the fastest (a foot near the turning centre)
MIN_SCALE = 0.2
#: the fastest foot on the wire, m/s (MOVE_LEG's speed field: :data:`hexotica.proto.MAX_SPEED`)
MAX_FOOT_SPEED = MAX_SPEED / 1000.0


@dataclass(frozen=True, slots=True)
class LegCommands:
    """What a body velocity asks of each leg (in the order of the centres it was computed for):
    its direction of travel (rad, DIRN), its stance speed relative to the fastest leg's, and
    the fastest foot's speed (m/s)."""

    alphas: tuple[float, ...]
    scales: tuple[float, ...]
    fastest: float


def leg_commands(twist: Twist, centres: Sequence[Sequence[float]]) -> LegCommands:
    """The twist-to-leg rule: for a leg whose foot stands on average at ``r`` (body frame, m),
    the body point above it moves at ``v + wz x r = (vx - wz r_y, vy + wz r_x)``; its direction
    is the leg's direction of travel and its size, relative to the fastest leg's, the leg's
    stance-speed scale (at least :data:`MIN_SCALE`). ValueError if a foot would have to move
    faster than the wire's :data:`MAX_FOOT_SPEED`, or slower than its 1 mm/s."""
    vel = [(twist.vx - twist.wz * c[1], twist.vy + twist.wz * c[0]) for c in centres]
    speeds = [math.hypot(vx, vy) for vx, vy in vel]
    fastest = max(speeds)
    if fastest > MAX_FOOT_SPEED:
        raise ValueError(f"{twist} needs a foot speed of {fastest * 1000:.0f} mm/s; the "
                         f"wire allows {MAX_FOOT_SPEED * 1000:.0f}")
    if fastest * 1000.0 < 1.0:
        raise ValueError(f"{twist} is slower than the wire's 1 mm/s foot speed")
    alphas = tuple(math.atan2(vy, vx) if s > 0 else 0.0
                   for (vx, vy), s in zip(vel, speeds, strict=True))
    return LegCommands(alphas, tuple(max(MIN_SCALE, s / fastest) for s in speeds), fastest)
