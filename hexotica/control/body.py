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

from hexotica.control.description import LegId, Module, RobotDescription, Side
from hexotica.control.kinematics import Vec3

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
