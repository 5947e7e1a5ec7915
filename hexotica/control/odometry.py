r"""Odometry: the body's pose from what its feet on the ground do.

Theory of operation
-------------------
A foot on the ground does not slip, so while the body moves with a twist ``(vx, vy, wz)``
(body frame, REP 103) a foot at ``r`` moves relative to the body with ``u = -(v + wz x r)``.
Given the feet on the ground and their velocities (pushing, or standing still), the twist is
the least-squares fit of those equations (:func:`fit_twist`), which is the rigid-body motion
that slips the feet least. With every grounded foot pushing the same way it is exactly that
push; a foot that stands while the others push makes the fit slower, as it would make a real
body (the seed's robot did the same sum, along its one direction of travel).

Two sources, one method:

- :class:`Odometer`: from the master's gait events as they happen (the stance strokes it sent,
  each of length ``stroke`` along the leg's direction of travel at the commanded speed), with
  each foot at the centre of its via points;
- :func:`measured_poses`: from sampled foot positions (a simulation's true feet), between two
  samples the displacement of the feet on the ground in both.

Poses are integrated in the frame the body started in (x forward, y left, heading
counter-clockwise), at every change of the twist (midpoint rule for the heading).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from hexotica.control.body import Pose, Twist
from hexotica.control.gait_log import LIFT_OFF, TOUCH_DOWN, GaitEvent

Vec2 = tuple[float, float]
#: seconds of poses a measured body twist is taken over (the live page's, the recording's)
TWIST_WINDOW = 0.5
#: a pose (x, y, heading) at a time: (t, x, y, heading)
PoseSample = tuple[float, float, float, float]


def fit_twist(points: Sequence[Vec2], velocities: Sequence[Vec2]) -> tuple[float, float, float]:
    """The body twist ``(vx, vy, wz)`` that best explains feet at ``points`` moving relative to
    the body with ``velocities`` (least squares; see the module docstring). No feet: zero; one
    foot: its push, no turn.

    Closed form about the feet's centroid ``c``: the body point there moves with the mean of
    ``a_i = -u_i``; the turn rate is ``sum((r_i - c) x (a_i - mean a)) / sum(|r_i - c|^2)``;
    then ``v = v_c - wz x c``. (:func:`fit_twist_lstsq` is the same solved by numpy, for the
    tests.)
    """
    n = len(points)
    if n == 0:
        return (0.0, 0.0, 0.0)
    cx = sum(p[0] for p in points) / n
    cy = sum(p[1] for p in points) / n
    ax = -sum(u[0] for u in velocities) / n
    ay = -sum(u[1] for u in velocities) / n
    num = den = 0.0
    for (rx, ry), (ux, uy) in zip(points, velocities, strict=True):
        dx, dy = rx - cx, ry - cy
        num += dx * (-uy - ay) - dy * (-ux - ax)
        den += dx * dx + dy * dy
    wz = num / den if den > 1e-18 else 0.0
    return (ax + wz * cy, ay - wz * cx, wz)


def fit_twist_lstsq(points: Sequence[Vec2],
                    velocities: Sequence[Vec2]) -> tuple[float, float, float]:
    """:func:`fit_twist` by ``numpy.linalg.lstsq`` on the stacked equations (the reference)."""
    n = len(points)
    if n == 0:
        return (0.0, 0.0, 0.0)
    if n == 1:
        return (-velocities[0][0], -velocities[0][1], 0.0)
    a = np.zeros((2 * n, 3))
    b = np.zeros(2 * n)
    for i, ((rx, ry), (ux, uy)) in enumerate(zip(points, velocities, strict=True)):
        a[2 * i] = (1.0, 0.0, -ry)
        a[2 * i + 1] = (0.0, 1.0, rx)
        b[2 * i], b[2 * i + 1] = -ux, -uy
    sol = np.linalg.lstsq(a, b, rcond=None)[0]
    return (float(sol[0]), float(sol[1]), float(sol[2]))


def integrate(pose: PoseSample, twist: tuple[float, float, float], t: float) -> PoseSample:
    """``pose`` advanced to time ``t`` at a constant body ``twist``."""
    t0, x, y, h = pose
    dt = t - t0
    vx, vy, wz = twist
    mid = h + 0.5 * wz * dt
    c, s = math.cos(mid), math.sin(mid)
    return (t, x + (c * vx - s * vy) * dt, y + (s * vx + c * vy) * dt, h + wz * dt)


def path_length(poses: Sequence[PoseSample]) -> float:
    """The length of the body's track through ``poses`` (m)."""
    return sum(math.dist(a[1:3], b[1:3]) for a, b in itertools.pairwise(poses))


class Odometer:
    """The pose from the stance strokes a gait commands, as they are commanded (feed it every
    :class:`~hexotica.control.gait.GaitEvent`, in order; :meth:`pose_at` any later time).

    A stance stroke (a move to lift-off sent to a leg that reported touch-down) pushes its foot
    backwards along the leg's direction of travel at the commanded speed until it has covered
    ``stroke`` or the leg reports lift-off, whichever comes first; a leg that reported
    touch-down or lift-off stands on the ground until it is sent into the air. ``centres`` are
    the feet's via-point centres in the body frame, in leg order.
    """

    def __init__(self, stroke: float, centres: Sequence[Vec2]) -> None:
        self.stroke = stroke
        self.centres = list(centres)
        n = len(self.centres)
        self.pose: PoseSample | None = None  # from the first event on
        self.poses: list[PoseSample] = []
        self._ground = [False] * n
        self._push: list[tuple[Vec2, float] | None] = [None] * n  # (foot velocity, until)
        self._reported: list[int | None] = [None] * n

    def feed(self, ev: GaitEvent) -> None:
        """Account for one gait event."""
        self._advance(ev.t)
        i = ev.leg
        if ev.kind == "reached":
            self._reported[i] = ev.via
            if ev.via in (TOUCH_DOWN, LIFT_OFF):
                self._ground[i] = True
            if ev.via == LIFT_OFF:
                self._push[i] = None
            return
        # a push: to lift-off from a foot on the ground (touch-down; or lift-off, where a
        # stroke stopped short: the shifting wave's next segment starts there)
        if ev.via == LIFT_OFF and self._reported[i] in (TOUCH_DOWN, LIFT_OFF) and ev.speed > 0:
            v = ev.speed / 1000.0
            self._push[i] = ((-v * math.cos(ev.alpha), -v * math.sin(ev.alpha)),
                             ev.t + self.stroke / v)
        else:
            self._push[i] = None
            if ev.via not in (TOUCH_DOWN, LIFT_OFF):
                self._ground[i] = False

    def pose_at(self, t: float) -> PoseSample:
        """The pose at ``t`` (not before the last event fed), without changing the state."""
        saved = (self.pose, len(self.poses), list(self._push))
        self._advance(t)
        out = self.pose if self.pose is not None else (t, 0.0, 0.0, 0.0)
        self.pose, n, self._push = saved
        del self.poses[n:]
        return out

    def track(self, t: float) -> list[PoseSample]:
        """Every pose so far, ending with the pose at ``t`` (see :meth:`pose_at`)."""
        return [*self.poses, self.pose_at(t)]

    def _advance(self, t: float) -> None:
        if self.pose is None:
            self.pose = (t, 0.0, 0.0, 0.0)
            self.poses.append(self.pose)
            return
        while self.pose[0] < t:
            ends = [p[1] for p in self._push if p is not None and self.pose[0] < p[1] < t]
            t1 = min(ends, default=t)
            legs = [i for i, g in enumerate(self._ground) if g]
            vel = [p[0] if (p := self._push[i]) is not None and p[1] > self.pose[0]
                   else (0.0, 0.0) for i in legs]
            self.pose = integrate(self.pose, fit_twist([self.centres[i] for i in legs], vel), t1)
            self.poses.append(self.pose)
            for i, p in enumerate(self._push):
                if p is not None and p[1] <= t1:
                    self._push[i] = None


def feet_step(pose: PoseSample, before: Sequence[Sequence[float]],
              after: Sequence[Sequence[float]], t: float, ground_z: float) -> PoseSample:
    """``pose`` (taken when the feet stood at ``before``) advanced to time ``t``, when they stand
    at ``after`` (body frame, in leg order), by the rigid motion of the feet lower than
    ``ground_z`` in both; unchanged if ``t`` is not later."""
    dt = t - pose[0]
    if dt <= 0:
        return pose
    pts, vel = [], []
    for a, b in zip(before, after, strict=True):
        if a[2] < ground_z and b[2] < ground_z:
            pts.append((0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])))
            vel.append(((b[0] - a[0]) / dt, (b[1] - a[1]) / dt))
    return integrate(pose, fit_twist(pts, vel), t)


def measured_poses(times: Sequence[float], feet: Sequence[Sequence[Sequence[float]]],
                   ground_z: float) -> list[PoseSample]:
    """Poses from sampled foot positions: ``feet[k][i]`` is foot ``i`` at ``times[k]`` in the
    body frame; a foot lower than ``ground_z`` in two successive samples is on the ground
    (:func:`feet_step` from one sample to the next)."""
    if not times:
        return []
    pose: PoseSample = (times[0], 0.0, 0.0, 0.0)
    out = [pose]
    for k in range(1, len(times)):
        if times[k] <= times[k - 1]:
            continue
        pose = feet_step(pose, feet[k - 1], feet[k], times[k], ground_z)
        out.append(pose)
    return out


class TwistMeter:
    """The body twist measured from poses over the last ``window`` seconds: feed it a pose
    ``(x, y, heading)`` (start frame) at each time, ask :meth:`twist` (body frame, REP 103:
    ``vx, vy`` m/s, ``wz`` rad/s; None until two poses ``window / 2`` apart or more)."""

    def __init__(self, window: float = TWIST_WINDOW) -> None:
        if not window > 0:
            raise ValueError(f"window must be positive, got {window}")
        self.window = window
        self._samples: list[PoseSample] = []

    def feed(self, t: float, x: float, y: float, heading: float) -> None:
        s = self._samples
        if s and t <= s[-1][0]:
            return
        s.append((t, x, y, heading))
        while len(s) > 2 and s[1][0] <= t - self.window:
            s.pop(0)

    def clear(self) -> None:
        """Forget every pose (a replay that jumped)."""
        self._samples.clear()

    def twist(self) -> tuple[float, float, float] | None:
        s = self._samples
        if len(s) < 2 or s[-1][0] - s[0][0] < self.window / 2:
            return None
        (t0, x0, y0, h0), (t1, x1, y1, h1) = s[0], s[-1]
        dt = t1 - t0
        dh = (h1 - h0 + math.pi) % (2.0 * math.pi) - math.pi
        mid = h0 + dh / 2
        c, sn = math.cos(mid), math.sin(mid)
        dx, dy = x1 - x0, y1 - y0
        return ((c * dx + sn * dy) / dt, (-sn * dx + c * dy) / dt, dh / dt)


class BodyTwists:
    """The body twist measured two ways over the last ``window`` seconds (:class:`TwistMeter`):
    from the odometry's pose and, in a simulation, from the true pose. Feed it each snapshot's
    poses in time order; :attr:`measured` and :attr:`truth` are None until there is one (and
    :attr:`truth` stays None without a simulation)."""

    def __init__(self, window: float = TWIST_WINDOW) -> None:
        self.window = window
        self._odometry = TwistMeter(window)
        self._truth = TwistMeter(window)
        self.measured: Twist | None = None
        self.truth: Twist | None = None

    def feed(self, t: float, odometry: Pose, truth: Pose | None = None) -> None:
        self._odometry.feed(t, odometry.x, odometry.y, odometry.heading)
        self.measured = _twist(self._odometry.twist())
        if truth is not None:
            self._truth.feed(t, truth.x, truth.y, truth.heading)
            self.truth = _twist(self._truth.twist())

    def clear(self) -> None:
        self._odometry.clear()
        self._truth.clear()
        self.measured = self.truth = None


def _twist(tw: tuple[float, float, float] | None) -> Twist | None:
    return None if tw is None else Twist(*tw)
