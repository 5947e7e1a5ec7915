r"""Steering: every stance foot moves with the body as one rigid body, from the next gait tick.

Theory of operation
-------------------
The 1997 protocol moves a foot only toward one of four via points, turned about their centre
``c`` by DIRN; a moving leg retargets to its current via point, turned (LEG.LIB
``leg_adj_via_pts``), MOVE_LEG to a moving leg starts a new straight move from where the foot is,
and STOP_LEG stops it where it is. With those three the master moves any stance foot along any
straight line at any speed (``../shared/REAIM.md``). All geometry here is in the body frame
(REP 103), where the stance via points of leg ``i`` at direction ``alpha`` are
``c_i + R d(alpha)`` (touch-down) and ``c_i - R d(alpha)`` (lift-off), ``d = (cos, sin)``,
``R`` half the stroke, for a left and a right leg alike (:func:`~hexotica.control.body.via_point`).

For a body twist ``(vx, vy, wz)`` the foot at ``r`` must move at ``u = -(v + wz x r)``.

- **A stance stroke** (the gait's move to lift-off from touch-down) and **a re-aim** (the twist
  changed while the foot pushes): from the foot's position ``p`` (the master's model: the last
  via point reported, then straight at the commanded speed), the ray along ``u`` leaves the stroke
  circle after ``lam = -q.u + sqrt((q.u)^2 - |q|^2 + R^2)``, ``q = p - c``; DIRN turns the
  lift-off point onto it (``alpha`` the angle of ``-(p + lam u - c)``) and MOVE_LEG gives the
  speed ``|u|`` (sent also with a DIRN to a stroke about to end: a slave whose foot already
  arrived does not retarget on DIRN, MOVE_LEG starts the new stroke from where it stands). The
  stroke lasts the gait's stance time ``T = stroke / stance speed`` (or what
  is left of it): the foot covers ``min(lam, |u| T)``, and where that is short of ``lam`` the
  master sends STOP_LEG when it is covered. Strokes started in the same tick (a tripod) end
  together, at the earliest of their ends. A slower leg takes a shorter stroke, never a longer
  phase, so the gaits' phase timing stays what it was. The line's direction is the body point's
  at the middle of the path (a few rounds of path -> middle -> direction): the chord of the arc.
- **A stuck foot** (at the edge of its circle, its line pointing out) stands; if it falls more
  than ``SLIP`` short of the phase, the strokes of its group end with it (a rigid body, not two
  feet pushing against one) and the gait may bring its legs in the air down at once
  (:meth:`~hexotica.control.gait.GaitBase.hurry`); if less, the others go on and it slips.
  A re-aimed group whose new lines leave the circles more than ``WAIT`` before the legs in the
  air would land on their normal swing (a change just after the stance touched down at the
  front of its circles) hurries them too, straight down from their lift if they land, for the
  twist the ramp heads to, within ``NEAR`` of where they lifted off (or, before they lift, of
  where they stand: a change to backwards as the phase turns). A foot more than ``LOW``
  of its way down from raised ahead is not turned any more (it would sweep along the ground and
  drag the body); if it would land more than ``NEAR`` from where the new twist wants it, the
  gait sends it back up toward raised ahead, aimed anew, and down again
  (:meth:`~hexotica.control.gait.GaitBase.restep`): aimed at the longest chord for the new
  twist whose start is within ``NEAR`` of where it was landing (a shorter first stroke), it
  comes straight down once it has risen ``RESTEP_RISE`` (:meth:`~GaitBase.come_down`; not
  while the stance still pushes, or it would stand against the push), no faster than it
  rose. A hurried move through the air is no
  faster than its joints follow along its line (``JOINT_SHARE`` of ``max_joint_speed``: the
  slave would scale it down and latch ERR_MTR_SPD_LTD).
- **A swing** lands where the next stroke needs the foot: the chord of length ``L = |u| T``
  along ``u``, ``h = sqrt(R^2 - L^2/4)`` from the centre (outward), starts on the circle at
  ``T0 = c + h n - (L/2) u``; DIRN to the angle of ``T0 - c`` is sent before the carry forward
  (2 -> 3), and again to a foot in the air whenever the twist changes; a swing lands for the
  twist the ramp heads to (the ramp is over by then). The lift (1 -> 2) keeps
  the stroke's direction, so it goes straight up. In straight walking ``L`` is the whole stroke,
  ``h = 0``, and every DIRN is the one the seed would send: the seed's walk is unchanged.
- **The command** is ramped toward the target at ``control.max_accel`` (m/s^2) and
  ``control.max_angular_accel`` (rad/s^2) of the robot description, one step per gait tick; the
  twist in force is never faster than the gait's stance speed allows (its swing must keep up).
  A zero twist stops every stance foot where it is (STOP_LEG) within a few ticks.

The master's foot model is open loop between reports (SND_STATUS has no position); each stance
starts from a reported touch-down, so its error does not accumulate past one stroke.

The envelope (:meth:`Steering.limits`): every foot's ``|v + wz x c_i|`` at most what the gait
was measured to follow within 15% (:data:`ENVELOPE`, below what its swing keeps up with and the
wire's 255 mm/s), and no turn about a point within :data:`PIVOT_CLEARANCE` of a foot's centre.
"""

from __future__ import annotations

import math
from collections.abc import Coroutine, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from hexotica.control import body
from hexotica.control.description import LegId, RobotDescription
from hexotica.control.gait import (
    LIFT_OFF,
    RAISED_AHEAD,
    RAISED_BEHIND,
    TOUCH_DOWN,
    LegTrack,
    Paths,
    foot_speed,
)
from hexotica.control.kinematics import LegKinematics, inverse

if TYPE_CHECKING:
    from hexotica.control.gait import GaitBase

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]
Twist3 = tuple[float, float, float]

#: a foot slower than this (m/s) does not push: it stands (the centre of a turn)
STILL = 0.0005
#: a stroke that would end this much (m) before its lift-off point is stopped by STOP_LEG
SHORT = 0.001
#: a foot whose line leaves its stroke circle less than this (m, a tenth of the stroke) short of
#: what the phase asks of
#: it stands for the rest (it slips that much, at most) rather than end its group's strokes: a
#: foot whose stroke circle turns about its own centre (a tight arc) has no straight line at all
SLIP = 0.006
#: a leg on its way up may come straight down when it lands this close (m) to where it lifted
NEAR = 0.015
#: a re-aimed stance group that ends this long (s) before the legs in the air would land on their
#: normal swing hurries them down (the body would stand waiting for them)
WAIT = 0.2
#: a foot this far (share of the path) down from raised ahead lands where it was aimed: a new
#: DIRN would carry it along the ground to its new touch-down point (dragging the body)
LOW = 0.5
#: a foot about to land is not sent back up if the legs that lift next end their strokes within
#: this long (s) and come straight back down (:meth:`Steering._next_lands_near`)
RESTEP_SLACK = 0.2
#: a foot sent back up to land again (:meth:`~hexotica.control.gait.GaitBase.restep`) comes
#: straight down to its new touch-down point once it has risen this high (m): the line down
#: from there stays off the ground, and it does not climb all the way to raised ahead first
RESTEP_RISE = 0.01
#: a hurried move through the air asks no joint for more than this share of its
#: ``max_joint_speed`` (the slave's course correction adds a little), checked at this many
#: points along its line
JOINT_SHARE = 0.85
JOINT_SAMPLES = 8
#: :meth:`Steering.clamp` looks for the envelope's edge at this many points of its line first
CLAMP_SCAN = 64
#: DIRN's wire unit is 1e-4 rad: a smaller change is not sent
ALPHA_EPS = 2e-4
#: a re-aim is skipped for a stroke due to end within this share of a gait tick
END_SLACK = 1.0
#: the fastest foot the wire carries (m/s)
WIRE_SPEED = 0.255
#: the published envelope: the fastest foot (m/s, body-point speed over a foot's via-point
#: centre) per gait, where the body's steady twist was measured within 15% of the command on
#: the packaged robot (``hexotica bench steer``); faster, the phases' fixed overhead (settling
#: into position, polling) takes a growing share. Never above 0.9 of what the gait's swing can
#: keep up with (``GaitBase.max_speed``) or the wire's 255 mm/s.
ENVELOPE: dict[str, float] = {"tripod": 0.075, "ripple": 0.030, "wave": 0.016}
ENVELOPE_SHARE = 0.9
#: the envelope leaves out turns about a point this close (m) to a foot's stroke centre: that
#: foot would have to circle its own centre, which no straight line inside its circle does (it
#: stands and slips, and the body follows the twist 20-25% short; measured in tripod)
PIVOT_CLEARANCE = 0.038


@dataclass(frozen=True, slots=True)
class Limits:
    """The published envelope of :meth:`hexotica.Robot.drive` in one gait (REP 103, SI units):
    each component's fastest magnitude alone, the combined rule (every foot's body-point speed
    ``|v + wz x c_i|`` at most ``foot_speed``) and the steering's acceleration limits."""

    gait: str
    vx: float  # m/s
    vy: float  # m/s
    wz: float  # rad/s
    foot_speed: float  # m/s
    accel: float  # m/s^2
    angular_accel: float  # rad/s^2
    #: no turn about a point closer than this (m) to a foot's stroke centre
    pivot_clearance: float = PIVOT_CLEARANCE


def ray_exit(q: Vec2, u: Vec2, radius: float) -> float:
    """How far (>= 0) the ray from ``c + q`` along unit ``u`` runs to the circle of ``radius``
    about ``c`` (REAIM.md's ``lam``); 0 for a point on or outside the circle moving out."""
    qu = q[0] * u[0] + q[1] * u[1]
    disc = qu * qu - (q[0] * q[0] + q[1] * q[1]) + radius * radius
    return max(0.0, -qu + math.sqrt(max(0.0, disc)))


class Segment:
    """A foot's straight move on the ground, stopped by time: from ``p0`` at loop time ``t0``
    along unit ``u`` at ``speed`` (m/s, as sent) for ``dist`` (m) (the body shift's and the
    posing's; a STOP_LEG ends it at the tick nearest ``t_end``)."""

    __slots__ = ("dist", "p0", "speed", "t0", "u")

    def __init__(self, p0: Vec2, u: Vec2, speed: float, t0: float, dist: float) -> None:
        self.p0, self.u, self.speed, self.t0, self.dist = p0, u, speed, t0, dist

    @property
    def t_end(self) -> float:
        return self.t0 + self.dist / self.speed

    def at(self, t: float) -> Vec2:
        s = max(0.0, min(self.dist, (t - self.t0) * self.speed))
        return (self.p0[0] + s * self.u[0], self.p0[1] + s * self.u[1])


class Stroke:
    """A stance foot's planned straight move: from ``p0`` at loop time ``t0`` along unit ``u``
    at ``speed`` (m/s, as sent) for ``dist`` (m), ending at ``t_end``; ``short`` if that is
    before its lift-off point (a STOP_LEG ends it)."""

    __slots__ = ("dist", "group", "lam", "p0", "short", "speed", "t0", "t_end", "u", "want")

    def __init__(self, p0: Vec2, u: Vec2, speed: float, t0: float, lam: float) -> None:
        self.p0, self.u, self.speed, self.t0, self.lam = p0, u, speed, t0, lam
        #: the strokes of one group (started in one gait step) end together
        self.group: tuple[int, int] = (0, 0)
        #: when the phase wants the stroke to end
        self.want = t0
        self.dist = lam
        self.t_end = t0 + lam / speed
        self.short = False

    def end_at(self, t_end: float) -> None:
        self.t_end = max(self.t0, min(t_end, self.t0 + self.lam / self.speed))
        self.dist = (self.t_end - self.t0) * self.speed
        self.short = self.lam - self.dist > SHORT

    def binding(self) -> float:
        """The end this stroke imposes on its group: its own end at the circle, unless that
        is at most SLIP short of what the phase wants (then it stands early, the others go
        on)."""
        own = self.t0 + self.lam / self.speed
        return own if self.speed * (self.want - own) > SLIP else self.want

    def at(self, t: float) -> Vec2:
        s = max(0.0, min(self.dist, (t - self.t0) * self.speed))
        return (self.p0[0] + s * self.u[0], self.p0[1] + s * self.u[1])


class Steering:
    """The master's steering over the legs ``ids`` (in the gait's track order) of ``desc``;
    see the module docstring. The Robot calls :meth:`command` with each new twist, :meth:`tick`
    once per gait tick before the gait's step, and a gait it :meth:`attach`\\ es hands it every
    move (:meth:`send`)."""

    def __init__(self, desc: RobotDescription, ids: Sequence[LegId], *, rate: float) -> None:
        self.desc = desc
        self.ids = list(ids)
        self.centres: list[Vec2] = [body.stance_centre(desc, i)[:2] for i in self.ids]
        p = desc.leg.via_points
        self.radius = 0.5 * math.dist(p[TOUCH_DOWN][:2], p[LIFT_OFF][:2])
        self.tolerance = desc.leg.in_position_tolerance
        self._kin = LegKinematics(desc.leg.geometry)
        self.accel = desc.control.max_accel
        self.angular_accel = desc.control.max_angular_accel
        self.tick_s = 1.0 / rate
        #: the twist commanded, and the one in force (ramped toward it)
        self.target: Twist3 = (0.0, 0.0, 0.0)
        self.current: Twist3 = (0.0, 0.0, 0.0)
        self._aimed: Twist3 = (0.0, 0.0, 0.0)  # the twist the strokes were last aimed for
        self._force_key: tuple[Twist3, float] | None = None  # in_force's last question
        self._force: Twist3 = (0.0, 0.0, 0.0)  # ... and answer
        n = len(self.ids)
        self.strokes: list[Stroke | None] = [None] * n
        #: where a foot stopped short stands (body frame), until it leaves the ground
        self.rest: list[Vec2 | None] = [None] * n
        #: each foot's last move off the stance stroke: from, to (via point, alpha)
        self._lines: list[tuple[tuple[int, float], tuple[int, float]] | None] = [None] * n
        self._shorts = False  # whether a stroke is waiting for its STOP_LEG
        #: the legs sent back up from on their way down (a restep), until they come down: when
        self._rising: dict[int, float] = {}
        #: a restepped foot's shorter first chord (half its length, m), until its stance
        self._reach: dict[int, float] = {}
        #: counters: re-aims sent (DIRN or MOVE to a pushing foot), strokes stopped short
        self.reaims = 0
        self.stops = 0

    # -- the envelope ------------------------------------------------------------------------

    def limits(self, gait: GaitBase | str) -> Limits:
        """The envelope in ``gait`` (a gait, or the name of one of the registry's; see
        :class:`Limits`)."""
        if isinstance(gait, str):
            from hexotica.control.gaits import make_gait

            legs: list[Any] = [_Shape(i) for i in self.ids]
            gait = make_gait(gait, legs, paths=Paths.of(self.desc.leg.via_points))
        measured = ENVELOPE.get(gait.name.split(" ")[0], WIRE_SPEED)
        top = min(WIRE_SPEED, gait.max_speed / 1000.0 * ENVELOPE_SHARE, measured)
        reach = max(math.hypot(cx, cy) for cx, cy in self.centres)
        return Limits(gait.name, top, top, top / reach, top, self.accel, self.angular_accel)

    def check(self, lim: Limits, vx: float, vy: float, wz: float) -> float:
        """The fastest foot's body-point speed (m/s) for the twist; ValueError naming the limit
        of ``lim`` (:meth:`limits`) it passes."""
        for name, value, top, unit in (("vx", vx, lim.vx, "m/s"), ("vy", vy, lim.vy, "m/s"),
                                       ("wz", wz, lim.wz, "rad/s")):
            if abs(value) > top + 1e-12:
                raise ValueError(f"{name} = {value:g} {unit} is outside Robot.limits.{name} = "
                                 f"{top:.4g} {unit} ({lim.gait})")
        if wz != 0.0:
            centre = (-vy / wz, vx / wz)
            for ident, c in zip(self.ids, self.centres, strict=True):
                if math.dist(centre, c) < lim.pivot_clearance:
                    raise ValueError(
                        f"({vx:g}, {vy:g}, {wz:g}) turns about ({centre[0]:.3f}, "
                        f"{centre[1]:.3f}) m, within Robot.limits.pivot_clearance = "
                        f"{lim.pivot_clearance:g} m of {ident.module.value} "
                        f"{ident.side.value}'s stroke centre")
        fastest = self.fastest((vx, vy, wz))
        if fastest > lim.foot_speed + 1e-12:
            raise ValueError(f"({vx:g}, {vy:g}, {wz:g}) needs a foot speed of "
                             f"{fastest * 1000:.0f} mm/s, outside Robot.limits.foot_speed = "
                             f"{lim.foot_speed * 1000:.0f} mm/s ({lim.gait})")
        return fastest

    def clamp(self, lim: Limits, old: Twist3, new: Twist3) -> tuple[Twist3, str | None]:
        """``new`` and None if it is inside ``lim``; else the twist nearest ``new`` inside it
        on the straight way from ``old`` (from standing still if ``old`` is outside too), and
        :meth:`check`'s message for ``new`` (the limit it passes). For a key of ``hexotica
        drive``, which steps one component: that component stops at the limit, the others stay."""
        try:
            self.check(lim, *new)
            return new, None
        except ValueError as exc:
            why = str(exc)
        start = old if self._inside(lim, old) else (0.0, 0.0, 0.0)

        def at(f: float) -> Twist3:
            return (start[0] + f * (new[0] - start[0]), start[1] + f * (new[1] - start[1]),
                    start[2] + f * (new[2] - start[2]))

        # the first way out along the line (the pivot rule makes the envelope non-convex):
        # a scan, then halving
        lo, hi = 0.0, 1.0
        for k in range(1, CLAMP_SCAN + 1):
            if not self._inside(lim, at(k / CLAMP_SCAN)):
                hi = k / CLAMP_SCAN
                break
            lo = k / CLAMP_SCAN
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self._inside(lim, at(mid)) else (lo, mid)
        best = at(lo)
        tidy = (round(best[0], 6), round(best[1], 6), round(best[2], 6))
        return (tidy if self._inside(lim, tidy) else best), why

    def _inside(self, lim: Limits, tw: Twist3) -> bool:
        try:
            self.check(lim, *tw)
        except ValueError:
            return False
        return True

    def fastest(self, tw: Twist3) -> float:
        """The fastest body-point speed over the feet's centres for twist ``tw`` (m/s)."""
        return max(math.hypot(*self._point_velocity(tw, c)) for c in self.centres)

    # -- the Robot's calls -------------------------------------------------------------------

    def attach(self, gait: GaitBase) -> None:
        """Steer ``gait`` (a walking gait; a bring-up routine is left as it is)."""
        from hexotica.control.exercise import Exercise

        gait.steer = None if isinstance(gait, Exercise) or not gait.steered else self

    def command(self, vx: float, vy: float, wz: float) -> None:
        """The twist to steer to from the next tick on (ramped: :attr:`current`)."""
        self.target = (float(vx), float(vy), float(wz))

    def tick(self, gait: GaitBase) -> Coroutine[Any, Any, None] | None:
        """One gait tick, before the gait's step: ramp the twist, re-aim the feet if it
        changed, stop the strokes that have covered their distance; the work to await, or None
        on the common tick that has nothing to do (which then costs no coroutine)."""
        if (self.current is self.target and self._force_key is not None
                and self._force_key[1] == gait.stance_speed and not self._shorts
                and not self._rising):
            return None
        return self._tick(gait)

    async def _tick(self, gait: GaitBase) -> None:
        now = gait.now()
        if self.current != self.target:
            self.current = self._ramp(self.current, self.target, self.tick_s)
            if self.current == self.target:
                self.current = self.target  # the same object: the next tick's quick test
        tw = self.in_force(gait)
        if tw != self._aimed and _differs(tw, self._aimed):
            self._aimed = tw
            await self._reaim(gait, tw, now)
        if self._rising and self._risen(gait, now) and not any(
                s is not None and not t.reached and s.t_end - now > RESTEP_SLACK
                for t, s in zip(gait.tracks, self.strokes, strict=True)):
            # (not while the stance pushes on: landed, it would stand against the push)
            gait.come_down()
        due = now + 0.5 * self.tick_s
        for i, s in enumerate(self.strokes):
            if s is None or not s.short or s.t_end > due:
                continue
            t = gait.tracks[i]
            if not t.reached and t.enabled:
                await self._stop_short(gait, t, s, now)
        self._note_shorts()

    def _note_shorts(self) -> None:
        self._shorts = any(s is not None and s.short for s in self.strokes)

    def in_force(self, gait: GaitBase) -> Twist3:
        """The twist in force, slowed where the gait's stance speed cannot keep up with it."""
        key: tuple[Twist3, float] = (self.current, float(gait.stance_speed))
        if key == self._force_key:
            return self._force
        tw = self._capped(gait, self.current)
        self._force_key, self._force = key, tw
        return tw

    def _capped(self, gait: GaitBase, tw: Twist3) -> Twist3:
        fastest = self.fastest(tw)
        cap = gait.stance_speed / 1000.0
        if fastest > cap > 0:
            k = cap / fastest
            tw = (tw[0] * k, tw[1] * k, tw[2] * k)
        return tw

    # -- the gait's moves --------------------------------------------------------------------

    async def send(self, gait: GaitBase, track: LegTrack, via: int, speed: float) -> None:
        """Send ``track``'s leg to ``via`` (the gait's :meth:`~GaitBase.send` when steered):
        a stance stroke aimed and timed for the twist in force, a swing aimed to land where the
        next stroke starts, anything else as the unsteered gait sends it."""
        i = track.index
        now = gait.now()
        tw = self.in_force(gait)
        alpha = track.alpha if track.via is None or track.reported is None else track.alpha_sent
        heading = alpha
        stroke: Stroke | None = None
        if via == LIFT_OFF and track.reported == TOUCH_DOWN and track.reached:
            p = self.foot(track)
            span = self.stance_time(gait)
            aim = self._aim(i, p, tw, span)
            if aim is None or math.isnan(aim[0]):
                # the centre of a turn stands; a stuck foot stands too, and the strokes of its
                # group end with it (no rigid motion is left to them)
                self._stand(gait, track, now, p)
                if aim is not None:
                    aim[1].t0, aim[1].want = now, now + span
                    aim[1].group = self._group(gait)
                    aim[1].end_at(now)
                    self.strokes[i] = aim[1]
                    if self._end_together(gait, aim[1]) <= now + 0.5 * self.tick_s:
                        gait.hurry(self._lands_near(gait, tw))
                self._note_shorts()
                return
            alpha, stroke = aim
            stroke.t0, stroke.want = now, now + span
            stroke.group = self._group(gait)
            stroke.end_at(now + span)
            self._end_together(gait, stroke)
            speed = stroke.speed * 1000.0
            heading = math.atan2(-stroke.u[1], -stroke.u[0])
        elif via == RAISED_AHEAD or (via == TOUCH_DOWN and (
                track.reported in (RAISED_BEHIND, RAISED_AHEAD)
                or track.via in (RAISED_BEHIND, RAISED_AHEAD))):
            # nearest to where the foot is (raised behind; touch-down for one sent back up)
            # or heading (a point in the air)
            ref = self._at(track, (TOUCH_DOWN if track.via == TOUCH_DOWN else RAISED_BEHIND)
                           if via == RAISED_AHEAD else (
                track.via if track.via in (RAISED_BEHIND, RAISED_AHEAD) else RAISED_AHEAD))
            goal = self._capped(gait, self.target)
            if via == RAISED_AHEAD and track.via == TOUCH_DOWN:  # a restep: land near
                near = self._restep_reach(gait, i, goal, ref)
                if near is not None:
                    self._reach[i] = near
            land = self.landing(gait, i, goal, ref)
            if land is not None:
                alpha = land
        # a restep coming down from part way up (:meth:`_risen`): where it is on its rise
        part = self._on_rise(track, now) if via == TOUCH_DOWN else None
        if part is not None:
            # no faster than it rose: a quicker reversal asks more of the motors than they give
            speed = min(speed, float(track.speed))
        if via == RAISED_AHEAD and track.via == TOUCH_DOWN:
            self._rising[i] = now  # a restep: it comes down once it has risen (_risen)
        elif not (via == RAISED_AHEAD and track.via == RAISED_AHEAD and i in self._rising):
            self._rising.pop(i, None)  # (aimed anew on its way up: it rises on)
        if stroke is None and track.via is not None:
            # from where the foot is heading (the line of a move sent again: where it began)
            line = self._lines[i] if track.via == via and not track.reached else None
            start = line[0] if line is not None else (track.via, track.alpha_sent)
            self._lines[i] = (start, (via, alpha))
            if speed > gait.air_speed:
                # a hurried move through the air: no faster than the joints follow on its line
                speed = max(float(gait.air_speed), min(speed, self._joint_bound(
                    i, part or self._at3(i, *start), self._at3(i, via, alpha))))
        if abs(body.wrap(alpha - track.alpha_sent)) > ALPHA_EPS:
            await track.leg.dirn(alpha)
            track.alpha_sent = alpha
        wire = foot_speed(speed)
        await track.leg.move(via, wire)
        # the move is under way from its acknowledgement on (the unsteered gait's time, too)
        sent = gait.now()
        if stroke is not None:
            stroke.t0 += sent - now
            stroke.t_end += sent - now
        track.via, track.speed, track.reached = via, wire, False
        track.sent_at = sent
        self.strokes[i] = stroke
        if via != LIFT_OFF:
            self.rest[i] = None
        if via in (LIFT_OFF, RAISED_BEHIND):
            self._reach.pop(i, None)  # landed (or lifting anew): its own chord from now on
        if stroke is None:
            heading = track.alpha_sent
        gait.log.add(sent, i, "move", via, wire, heading)
        self._note_shorts()

    # -- geometry ----------------------------------------------------------------------------

    def stance_time(self, gait: GaitBase) -> float:
        """How long a stance stroke lasts in ``gait``: the stroke at its stance speed (s)."""
        return 2.0 * self.radius / (gait.stance_speed / 1000.0)

    def foot(self, track: LegTrack) -> Vec2:
        """Where the master believes ``track``'s foot is (body frame) on the ground."""
        i = track.index
        s = self.strokes[i]
        if s is not None and not track.reached:
            return s.at(_now())
        if self.rest[i] is not None:
            return self.rest[i]  # type: ignore[return-value]
        via = track.reported if track.reported in (TOUCH_DOWN, LIFT_OFF) else TOUCH_DOWN
        x, y, _ = body.via_point(self.desc, self.ids[i], via, track.alpha_sent)
        return (x, y)

    @staticmethod
    def _point_velocity(tw: Twist3, r: Vec2) -> Vec2:
        return (tw[0] - tw[2] * r[1], tw[1] + tw[2] * r[0])

    def _aim(self, i: int, p: Vec2, tw: Twist3, span: float) -> tuple[float, Stroke] | None:
        """DIRN's alpha and the stroke along which the foot at ``p`` follows twist ``tw`` for
        ``span`` seconds at most; None if the foot is to stand (it need not move), alpha NaN
        and a stroke of length 0 if it is stuck (its line leaves the stroke circle at once).
        The direction is the body point's at the middle of the path (a turning body's feet move
        on arcs; this chord is the arc's), found by a few rounds of path -> middle ->
        direction."""
        c = self.centres[i]
        q = (p[0] - c[0], p[1] - c[1])
        mid = p
        u: Vec2 = (0.0, 0.0)
        sp = lam = 0.0
        for _ in range(3):
            vx, vy = self._point_velocity(tw, mid)
            sp = math.hypot(vx, vy)
            if sp < STILL:
                return None
            u = (-vx / sp, -vy / sp)
            lam = ray_exit(q, u, self.radius)
            half = 0.5 * min(lam, sp * span)
            mid = (p[0] + half * u[0], p[1] + half * u[1])
        wire = foot_speed(sp * 1000.0) / 1000.0
        if lam < SHORT:  # stuck: the line leaves the stroke circle at once
            return math.nan, Stroke(p, u, wire, 0.0, 0.0)
        ex, ey = q[0] + lam * u[0], q[1] + lam * u[1]
        alpha = math.atan2(-ey, -ex)
        return alpha, Stroke(p, u, wire, 0.0, lam)

    def landing(self, gait: GaitBase, i: int, tw: Twist3,
                ref: Sequence[float] | None = None) -> float | None:
        """:meth:`_landing` for leg ``i``, on the shorter chord of a restep until it lands."""
        reach = self._reach.get(i)
        if reach is None:
            return self._landing(gait, i, tw, ref)
        return self._landing(gait, i, tw, ref, reach)

    def _restep_reach(self, gait: GaitBase, i: int, tw: Twist3, ref: Vec2) -> float | None:
        """The longest half chord (m) for ``tw`` whose start lies within NEAR of ``ref`` (a
        foot sent back up from nearly down lands near: a shorter first stroke, sooner), or
        None if even a short one does not."""
        half = self.radius
        while half >= 0.25 * self.radius:
            land = self._landing(gait, i, tw, ref, half)
            if land is None:
                return None
            a = body.via_point(self.desc, self.ids[i], TOUCH_DOWN, land)
            if math.dist(a[:2], ref[:2]) <= NEAR:
                return half
            half -= 0.001
        return None

    def _landing(self, gait: GaitBase, i: int, tw: Twist3,
                 ref: Sequence[float] | None = None, reach: float | None = None) -> float | None:
        """The direction (DIRN) whose touch-down point starts the next stroke's chord for twist
        ``tw`` (module docstring); None if the foot is not to push. A chord shorter than the
        stroke has two places, either side of the centre: the one whose start is nearer ``ref``
        (where the foot is or is heading: in steady state the side of the chord it just
        pushed), else the outward one (the wider support polygon)."""
        best: tuple[float, Vec2] | None = None
        for side in ((1.0, -1.0) if ref is not None else (1.0,)):
            start = self._chord_start(gait, i, tw, side, reach)
            if start is None:
                return None
            d = 0.0 if ref is None else math.dist(start, ref[:2])
            if best is None or d < best[0] - 1e-9:
                best = (d, start)
        assert best is not None
        c = self.centres[i]
        return math.atan2(best[1][1] - c[1], best[1][0] - c[0])

    def _chord_start(self, gait: GaitBase, i: int, tw: Twist3, side: float,
                     reach: float | None = None) -> Vec2 | None:
        c = self.centres[i]
        r = c
        T = self.stance_time(gait)
        R = self.radius
        start: Vec2 | None = None
        for _ in range(3):  # the chord's middle sets the speed, the speed the chord
            vx, vy = self._point_velocity(tw, r)
            sp = math.hypot(vx, vy)
            if sp < STILL:
                return None
            u = (-vx / sp, -vy / sp)
            # the chord is the phase's push and the in-position tolerance: the slave reports
            # the foot there that much before the end, at the end of the phase
            half = min(0.5 * (sp * T + self.tolerance), R, R if reach is None else reach)
            h = math.sqrt(max(0.0, R * R - half * half))
            n = (-u[1], u[0])
            if (n[0] * c[0] + n[1] * c[1]) * side < 0:  # side 1: outward
                n = (-n[0], -n[1])
            r = (c[0] + h * n[0], c[1] + h * n[1])
            start = (r[0] - half * u[0], r[1] - half * u[1])
        return start

    def _at3(self, i: int, via: int, alpha: float) -> Vec3:
        """Via point ``via`` of leg ``i`` turned for ``alpha``, in the leg's own frame."""
        ident = self.ids[i]
        return body.to_leg(self.desc, ident, body.via_point(self.desc, ident, via, alpha))

    def _joint_bound(self, i: int, a: Vec3, b: Vec3) -> float:
        """The fastest foot speed (mm/s) on the straight line ``a`` -> ``b`` (leg frame) at
        which no joint of leg ``i`` needs more than JOINT_SHARE of its ``max_joint_speed`` (the
        slave would scale the move down and latch ERR_MTR_SPD_LTD)."""
        d = math.dist(a, b)
        if d < 1e-6:
            return float(WIRE_SPEED * 1000.0)
        u = tuple((b[k] - a[k]) / d for k in range(3))
        geom = self.desc.leg.geometry
        peak = 0.0
        for n in range(JOINT_SAMPLES + 1):
            f = n / JOINT_SAMPLES
            q = inverse(geom, [a[k] + f * (b[k] - a[k]) for k in range(3)]).q
            if not all(math.isfinite(x) for x in q):
                continue
            jv = self._kin.joint_velocities(float(q[0]), float(q[1]), float(q[2]),
                                            (u[0], u[1], u[2]))
            peak = max(peak, *(abs(x) for x in jv))
        if peak <= 0.0:
            return float(WIRE_SPEED * 1000.0)
        return JOINT_SHARE * self.desc.leg.max_joint_speed / peak * 1000.0

    def _at(self, t: LegTrack, via: int) -> Vec2:
        """Where via point ``via`` of ``t``'s leg is, turned as last sent (body frame)."""
        x, y, _ = body.via_point(self.desc, self.ids[t.index], via, t.alpha_sent)
        return (x, y)

    # -- what the ticks do -------------------------------------------------------------------

    def _ramp(self, cur: Twist3, target: Twist3, dt: float) -> Twist3:
        dvx, dvy = target[0] - cur[0], target[1] - cur[1]
        dv = math.hypot(dvx, dvy)
        step = self.accel * dt
        if dv > step:
            dvx, dvy = dvx * step / dv, dvy * step / dv
        dw = target[2] - cur[2]
        wstep = self.angular_accel * dt
        dw = max(-wstep, min(wstep, dw))
        return (cur[0] + dvx, cur[1] + dvy, cur[2] + dw)

    async def _reaim(self, gait: GaitBase, tw: Twist3, now: float) -> None:
        """Every pushing foot along the twist ``tw`` from where it is, for what is left of its
        stroke's time; every foot in the air to land where the next stroke starts."""
        groups: dict[tuple[int, int], list[tuple[LegTrack, Stroke | None, float]]] = {}
        goal = self._capped(gait, self.target)  # a foot in the air lands after the ramp
        for t in gait.tracks:
            s = self.strokes[t.index]
            if not t.enabled or t.reached:
                continue
            if s is not None:
                if s.t_end - now < END_SLACK * self.tick_s:
                    continue  # about to end: let it
                groups.setdefault(s.group, []).append((t, s, s.t_end))
            elif t.via in (RAISED_AHEAD, TOUCH_DOWN) and (
                    t.via == RAISED_AHEAD or t.reported in (LIFT_OFF, RAISED_BEHIND,
                                                            RAISED_AHEAD)):
                # (a foot sent to touch-down from lift-off comes straight down from its lift:
                # a hurried tripod's; on the ground a gait never moves it that way)
                if t.via == TOUCH_DOWN and t.reported == RAISED_AHEAD and (
                        (now - t.sent_at) * t.speed / 1000.0 > LOW * gait.paths.lower):
                    # nearly down: turned now, it would sweep along the ground; if it lands far
                    # from where the twist the ramp heads to wants it, it goes back up
                    if self._lands_far(gait, t, goal) and not self._next_lands_near(
                            gait, goal, now):
                        gait.restep()
                    continue
                land = self.landing(gait, t.index, goal, self._at(t, t.via))
                if land is not None and abs(body.wrap(land - t.alpha_sent)) > ALPHA_EPS:
                    await t.leg.dirn(land)
                    t.alpha_sent = land
        span = self.stance_time(gait)
        for members in groups.values():
            new: list[tuple[LegTrack, float, Stroke | None]] = []
            for t, s, _ in members:
                assert s is not None
                p = s.at(now)
                aim = self._aim(t.index, p, tw, span)
                if aim is None and any(self.target):
                    # the ramp passes through (near) zero on its way to a new twist: creep
                    # toward the new direction rather than end the stroke
                    aim = self._aim(t.index, p, self.target, span)
                    if aim is not None:
                        aim[1].speed = 0.001
                if aim is None:
                    new.append((t, 0.0, None))
                    continue
                alpha, fresh = aim
                # a re-aimed stroke runs on as far as its line allows, up to a whole stance
                # (not only to the old phase's end: the legs in the air may now need longer)
                fresh.t0, fresh.want = now, now + span
                fresh.group = s.group  # the strokes started together still end together
                fresh.end_at(now + span)
                new.append((t, alpha, fresh))
            ends = [ns.binding() for _, _, ns in new if ns is not None]
            end = min(ends, default=now)
            if any(ns is not None for _, _, ns in new) and (
                    end <= now + 0.5 * self.tick_s or end + WAIT < self._swing_lands(gait, now)):
                # a stuck foot ended its group, or the new lines leave the circles long before
                # the legs in the air would land: let them come down sooner (straight down if
                # they land, for the twist the ramp heads to, about where they lifted off)
                gait.hurry(self._lands_near(gait, goal))
            collapsed = end <= now + 0.5 * self.tick_s
            for t, alpha, planned in new:
                if planned is None or collapsed or math.isnan(alpha) or \
                        planned.t0 + planned.lam / planned.speed <= now + 0.5 * self.tick_s:
                    s = self.strokes[t.index]
                    assert s is not None
                    s.end_at(now)
                    s.short = True
                    await self._stop_short(gait, t, s, now)
                    continue
                planned.end_at(end)
                await self._redirect(gait, t, alpha, planned, now)

    async def _redirect(self, gait: GaitBase, t: LegTrack, alpha: float, s: Stroke,
                        now: float) -> None:
        old = self.strokes[t.index]
        wire = foot_speed(s.speed * 1000.0)
        turned = abs(body.wrap(alpha - t.alpha_sent)) > ALPHA_EPS
        if turned:
            await t.leg.dirn(alpha)  # the moving foot retargets to its lift-off point, turned
            t.alpha_sent = alpha
        # a slave whose foot has already arrived (in position within its tolerance, not yet
        # polled) does not retarget on DIRN (LEG.LIB turns a moving leg's target only): the
        # MOVE_LEG starts the new stroke from where it stands
        ended = old is None or old.t_end - now < 2.0 * self.tick_s + self.tolerance / max(
            old.speed, STILL)
        if wire != t.speed or not turned or ended:
            await t.leg.move(LIFT_OFF, wire)
            t.speed = wire
        self.strokes[t.index] = s
        self.reaims += 1
        if old is None or turned or wire != foot_speed(old.speed * 1000.0):
            gait.log.add(now, t.index, "move", LIFT_OFF, wire,
                         math.atan2(-s.u[1], -s.u[0]))

    async def _stop_short(self, gait: GaitBase, t: LegTrack, s: Stroke, now: float) -> None:
        """End a stroke where it is (STOP_LEG): the gait sees the stance done, at lift-off."""
        await t.leg.stop()
        self.stops += 1
        self.rest[t.index] = s.at(now)
        self.strokes[t.index] = None
        t.via = LIFT_OFF
        t.reached, t.reported, t.reported_at = True, LIFT_OFF, now
        gait.log.add(now, t.index, "reached", LIFT_OFF)

    def _stand(self, gait: GaitBase, t: LegTrack, now: float, p: Vec2) -> None:
        """A stance for a foot that does not push: it is done at once, where it stands."""
        self.rest[t.index] = p
        self.strokes[t.index] = None
        t.via = LIFT_OFF
        t.reached, t.reported, t.reported_at, t.sent_at = True, LIFT_OFF, now, now
        gait.log.add(now, t.index, "reached", LIFT_OFF)

    def _lands_near(self, gait: GaitBase, tw: Twist3) -> bool:
        """Whether every leg on its way up lands, for ``tw``, within NEAR of where it lifted off
        (then it may come straight down); False if none is on its way up (a leg about to lift
        finishes its lift first, or it would drag along the ground)."""
        rising = False
        for t in gait.tracks:
            if not t.enabled or t.reached or t.via != RAISED_BEHIND:
                continue
            rising = True
            land = self.landing(gait, t.index, tw, self._at(t, LIFT_OFF))
            if land is None:
                return False
            a = body.via_point(self.desc, self.ids[t.index], TOUCH_DOWN, land)
            b = body.via_point(self.desc, self.ids[t.index], LIFT_OFF, t.alpha_sent)
            if math.dist(a[:2], b[:2]) > NEAR:
                return False
        if not rising:
            # the legs about to lift (at lift-off, their strokes done, not stopped short) come
            # straight back down if they land, for the twist the ramp heads to, where they stand
            # (a change to backwards as the phase turns)
            goal = self._capped(gait, self.target)
            lifting = [t for t in gait.tracks if t.enabled and t.reached and t.via == LIFT_OFF
                       and t.reported == LIFT_OFF and self.rest[t.index] is None]
            for t in lifting:
                land = self.landing(gait, t.index, goal, self._at(t, LIFT_OFF))
                if land is None:
                    return False
                a = body.via_point(self.desc, self.ids[t.index], TOUCH_DOWN, land)
                if math.dist(a[:2], self._at(t, LIFT_OFF)) > NEAR:
                    return False
            return bool(lifting)
        return rising

    def _on_rise(self, t: LegTrack, now: float) -> Vec3 | None:
        """Where ``t``'s foot is on its way back up (a restep; leg frame), else None."""
        since = self._rising.get(t.index)
        line = self._lines[t.index]
        if since is None or line is None or t.via != RAISED_AHEAD:
            return None
        a, b = self._at3(t.index, *line[0]), self._at3(t.index, *line[1])
        length = math.dist(a, b)
        f = 1.0 if length <= 0.0 else min(1.0, (now - since) * t.speed / 1000.0 / length)
        return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]))

    def _risen(self, gait: GaitBase, now: float) -> bool:
        """Whether every leg sent back up (a restep) has risen RESTEP_RISE on its line (from
        where it was heading down to raised ahead, turned anew), or arrived."""
        for i in self._rising:
            p = self._on_rise(gait.tracks[i], now)
            line = self._lines[i]
            if p is None or line is None or gait.tracks[i].reached:
                continue
            if p[2] - self._at3(i, *line[0])[2] < RESTEP_RISE:
                return False
        return True

    def _next_lands_near(self, gait: GaitBase, tw: Twist3, now: float) -> bool:
        """Whether the legs that lift next (every one at or on its way to lift-off) are about
        to (their strokes end within RESTEP_SLACK) and land, for ``tw``, within NEAR of where
        they lift off: then they come straight back down, sooner than a foot about to land
        goes back up and down again (a change to backwards as the stance ends)."""
        legs = [t for t in gait.tracks if t.enabled and t.via == LIFT_OFF]
        for t in legs:
            s = self.strokes[t.index]
            if not t.reached and (s is None or s.t_end - now > RESTEP_SLACK):
                return False
            land = self.landing(gait, t.index, tw, self._at(t, LIFT_OFF))
            if land is None:
                return False
            a = body.via_point(self.desc, self.ids[t.index], TOUCH_DOWN, land)
            if math.dist(a[:2], self._at(t, LIFT_OFF)) > NEAR:
                return False
        return bool(legs)

    def _lands_far(self, gait: GaitBase, t: LegTrack, tw: Twist3) -> bool:
        """Whether ``t``'s foot, on its way down, lands more than NEAR from where the next
        stroke for ``tw`` starts."""
        land = self.landing(gait, t.index, tw, self._at(t, TOUCH_DOWN))
        if land is None:
            return False
        a = body.via_point(self.desc, self.ids[t.index], TOUCH_DOWN, land)
        return math.dist(a[:2], self._at(t, TOUCH_DOWN)) > NEAR

    def _swing_lands(self, gait: GaitBase, now: float) -> float:
        """When the last leg in the air would land on its normal path (loop time; ``now`` if
        none is in the air): what is left of its move at its speed, then the rest of the swing
        (lift, carry forward, lower) at the gait's air speed."""
        paths = gait.paths
        after = {RAISED_BEHIND: paths.forward + paths.lower, RAISED_AHEAD: paths.lower,
                 TOUCH_DOWN: 0.0}
        length = {RAISED_BEHIND: paths.lift, RAISED_AHEAD: paths.forward,
                  TOUCH_DOWN: paths.lower}
        air = max(gait.air_speed, 1) / 1000.0
        last = now
        for t in gait.tracks:
            if not t.enabled or t.via not in after:
                continue
            if t.via == TOUCH_DOWN and t.reported not in (RAISED_BEHIND, RAISED_AHEAD):
                continue  # on the ground, or a first move
            if t.reached and t.via == TOUCH_DOWN:
                continue
            left = 0.0 if t.reached else max(
                0.0, length[t.via] - (now - t.sent_at) * max(t.speed, 1) / 1000.0)
            last = max(last, now + left / (max(t.speed, 1) / 1000.0) + after[t.via] / air)
        return last

    @staticmethod
    def _group(gait: GaitBase) -> tuple[int, int]:
        """The group of a stroke started now: the gait's step (handler call) under way."""
        return (id(gait), gait.calls)

    def _end_together(self, gait: GaitBase, stroke: Stroke) -> float:
        """Strokes started in this same tick end together, at the earliest end one of them
        imposes (:meth:`Stroke.binding`); that end."""
        same = [s for s in self.strokes if s is not None and s.group == stroke.group
                and s is not stroke]
        end = min([stroke.binding(), *(s.binding() for s in same)])
        for s in [*same, stroke]:
            s.end_at(end)
        return end


def check_command(desc: RobotDescription, gait: str, vx: float, vy: float, wz: float) -> None:
    """ValueError naming the limit if :meth:`hexotica.Robot.drive` would refuse the twist in
    ``gait`` (for a command line, which checks its options before it starts)."""
    s = Steering(desc, [leg for spec in desc.slaves for leg in spec.legs], rate=50.0)
    s.check(s.limits(gait), vx, vy, wz)


class _Shape:
    """A leg's place, enough to build a gait object for its limits (nothing is sent)."""

    def __init__(self, ident: LegId) -> None:
        self.module, self.side = ident.module, ident.side


def _differs(a: Twist3, b: Twist3) -> bool:
    return abs(a[0] - b[0]) > 1e-5 or abs(a[1] - b[1]) > 1e-5 or abs(a[2] - b[2]) > 1e-5


def _now() -> float:
    import asyncio

    return asyncio.get_running_loop().time()
