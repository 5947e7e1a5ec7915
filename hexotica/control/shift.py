r"""The body shift: a wave over the legs left that moves the body before each lift.

Theory of operation
-------------------
Without a corner leg the plain wave has no stable order (``stability.wave_order``: the centre
of mass lies on a diagonal of the support whichever leg swings next to the gap). The shifting
wave moves the body before each lift so that the centre of mass stays inside the support
polygon of the legs that stay down, by a margin in the master's model.

Each phase, one leg ``j`` swings; before and while it does, every stance foot moves along one
straight segment, all by the same vector (a rigid move of the body over the feet, in the body
frame), through the steering's stance mechanism only (``../shared/REAIM.md``): DIRN turns the
lift-off point onto the foot's line, MOVE_LEG to it at the segment's speed, STOP_LEG when the
segment is covered:

    shift   every foot down, ``j`` included, moves by ``s``          (the body moves by -s)
    swing   ``j`` lifts, is carried and put down; the others move by ``w``

The gait walks a plan (:class:`~hexotica.control.shift_plan.ShiftPlan`: which leg, ``s``,
``w`` and where it lands, phase by phase: a start-up, then a cycle over and over), worked out
before the walk and checked on the master's model: every foot inside its stroke circle (radius
``R`` about its via-point centre: the only points the via points reach) at both ends of both
segments, and the centre of mass (the body's centre) inside the support of the legs other than
``j`` by a margin at both ends of the swing (the margin of a point translating along a line
inside a convex polygon is concave: the ends are the worst). :func:`plan_for` finds it with no
search for the packaged robot description (a table of the plans the linear programs of
:mod:`~hexotica.control.shift_plan` found offline: :func:`~hexotica.control.shift_plan.
tabulated`), and with the greedy search :func:`greedy_plan` for any other geometry. The greedy
plan takes, each phase, the shift of :func:`plan_phase` (on a grid, :data:`MARGIN` kept, the
total ``s + w`` nearest the walk's nominal share of a phase, :data:`PER_PHASE`, ``w`` as long
as it can be) and lands ``j`` by :func:`landing` (on its circle, ahead, sideways where the
others stand); it walks a lost front or mid leg, not a lost rear one (docs/faults.md).

The master's model of the feet is open loop (the segments at their speeds, for the time they
ran); every landing is a via point, so the error does not outlast a cycle. The body walks
straight forward, backward, left or right, a plan for each; a turn, or a twist between those
headings, is not followed while the body shifts.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from hexotica.control import body
from hexotica.control.description import LegId, RobotDescription
from hexotica.control.gait import (
    LIFT_OFF,
    RAISED_AHEAD,
    RAISED_BEHIND,
    TOUCH_DOWN,
    GaitBase,
    LegProxy,
    LegTrack,
    Paths,
    foot_speed,
)
from hexotica.control.shift_plan import (
    Phase,
    ShiftPlan,
    replay,
    reversed_plan,
    rounded,
    start_feet,
    step,
    tabulated,
)
from hexotica.control.stability import hull_indices
from hexotica.control.steer import Segment, ray_exit

Vec2 = tuple[float, float]

#: the static margin (m) every plan keeps in the master's model (the ground truth measured
#: above 1.5 cm: docs/faults.md)
MARGIN = 0.017
#: how far inside its stroke circle (m) a planned foot stays (a via point is on it)
EDGE = -1e-9
#: the grid of shifts tried (m)
GRID = 0.002
#: the walk's nominal share of a phase (m of foot travel against the direction of travel)
PER_PHASE = 0.015
#: the segment the stance feet travel during a swing (m), longest first
SWING_TRAVEL = (0.015, 0.010, 0.006, 0.003, 0.0)
#: the shift's foot speed (mm/s): a STOP_LEG goes out at the gait tick nearest a segment's
#: end, so a foot may stop up to half a tick off (0.6 mm at this speed, 1.5 mm at 150 mm/s,
#: which cost the true margin up to 0.4 cm against the model's: docs/faults.md)
SHIFT_SPEED = 60.0


def _grid(radius: float) -> tuple[np.ndarray, np.ndarray]:
    n = round(2 * radius / GRID)
    ax = np.arange(-n, n + 1) * GRID
    gx, gy = np.meshgrid(ax, ax)
    return gx.ravel(), gy.ravel()


def _inside(feet: dict[int, Vec2], centres: Sequence[Vec2], legs: Sequence[int],
            dx: np.ndarray, dy: np.ndarray, radius: float) -> np.ndarray:
    """Which moves (dx, dy) keep every foot of ``legs`` inside its stroke circle."""
    ok = np.ones(dx.shape, dtype=bool)
    r2 = (radius - EDGE) ** 2
    for i in legs:
        ox, oy = feet[i][0] - centres[i][0], feet[i][1] - centres[i][1]
        ok &= (ox + dx) ** 2 + (oy + dy) ** 2 <= r2
    return ok


def _margins(feet: dict[int, Vec2], legs: Sequence[int], dx: np.ndarray,
             dy: np.ndarray) -> np.ndarray:
    """The margin of the body's centre over the feet of ``legs`` moved by each (dx, dy): the
    least signed distance to the support's edge lines (exact inside; negative outside)."""
    pts = [feet[i] for i in legs]
    hull = [pts[k] for k in hull_indices(pts)]
    if len(hull) < 3:
        return np.full(dx.shape, -np.inf)
    out = np.full(dx.shape, np.inf)
    for (ax, ay), (bx, by) in zip(hull, hull[1:] + hull[:1], strict=True):
        ex, ey = bx - ax, by - ay
        length = math.hypot(ex, ey)
        # the centre, relative to the moved edge: (0 - (a + d)); counter-clockwise: inside left
        dist = (ex * (-(ay + dy)) - ey * (-(ax + dx))) / length
        out = np.minimum(out, dist)
    return out


def plan_phase(centres: Sequence[Vec2], feet: dict[int, Vec2], legs: Sequence[int], swing: int,
               radius: float, heading: Vec2 = (1.0, 0.0),
               margin: float | None = None, mirror: bool = False
               ) -> tuple[Vec2, Vec2, float] | None:
    """The shift ``s`` and the swing's travel ``w`` (m, body frame, the feet's motion) before
    and during the swing of leg ``swing`` (module docstring), and the least margin they keep;
    None if no shift keeps ``margin``. ``feet`` maps each leg of ``legs`` (those walking) to
    where its foot stands; ``heading`` is the unit direction of travel."""
    if mirror:  # plan the mirror image (left for right), and mirror the plan back
        got = plan_phase([(x, -y) for x, y in centres], {i: (x, -y) for i, (x, y) in feet.items()},
                         legs, swing, radius, (heading[0], -heading[1]), margin)
        return None if got is None else ((got[0][0], -got[0][1]), (got[1][0], -got[1][1]),
                                         got[2])
    margin = MARGIN if margin is None else margin
    stay = [i for i in legs if i != swing]
    want = (-PER_PHASE * heading[0], -PER_PHASE * heading[1])
    sx, sy = _grid(radius)
    ok_s = _inside(feet, centres, legs, sx, sy, radius)
    m_s = _margins(feet, stay, sx, sy)
    for travel in SWING_TRAVEL:
        w = (-travel * heading[0], -travel * heading[1])
        ex, ey = sx + w[0], sy + w[1]
        m = np.minimum(m_s, _margins(feet, stay, ex, ey))
        ok = ok_s & _inside(feet, centres, stay, ex, ey, radius) & (m >= margin)
        if not ok.any():
            continue
        miss = np.where(ok, np.hypot(ex - want[0], ey - want[1]), np.inf)
        k = int(np.argmin(miss))
        return (float(sx[k]), float(sy[k])), w, float(m[k])
    return None


def landing(centres: Sequence[Vec2], feet: dict[int, Vec2], legs: Sequence[int], swing: int,
            radius: float, heading: Vec2 = (1.0, 0.0)) -> Vec2:
    """Where leg ``swing`` lands: on its stroke circle, ahead along ``heading``, offset across
    it as the other feet stand (their mean, at most 0.8 of the radius)."""
    nx, ny = -heading[1], heading[0]
    offs = [(feet[i][0] - centres[i][0]) * nx + (feet[i][1] - centres[i][1]) * ny
            for i in legs if i != swing]
    side = max(-0.8 * radius, min(0.8 * radius, sum(offs) / max(1, len(offs))))
    ahead = math.sqrt(radius * radius - side * side)
    c = centres[swing]
    return (c[0] + ahead * heading[0] + side * nx, c[1] + ahead * heading[1] + side * ny)


def next_plan(centres: Sequence[Vec2], feet: dict[int, Vec2], order: Sequence[int], k: int,
              radius: float, heading: Vec2 = (1.0, 0.0), mirror: bool = False
              ) -> tuple[int, Vec2, Vec2, float] | None:
    """The next phase from phase ``k`` of ``order`` on: the first leg, in the order's turn,
    whose swing has a plan (:func:`plan_phase`), as (its index into ``order``, s, w, margin);
    None if none has."""
    for d in range(len(order)):
        kk = (k + d) % len(order)
        plan = plan_phase(centres, feet, order, order[kk], radius, heading, mirror=mirror)
        if plan is not None:
            return (kk, *plan)
    return None


def simulate(centres: Sequence[Vec2], order: Sequence[int], radius: float,
             start: dict[int, Vec2], cycles: int = 10,
             mirror: bool = False) -> ShiftPlan | None:
    """The greedy walk of the shifting wave in ``order`` from the feet at ``start`` (each phase
    :func:`next_plan`, each landing :func:`landing`), as a plan: stopped as soon as the model's
    state (the feet, rounded to the micrometre, and the next leg) repeats, the phases from the
    first visit of that state on being the cycle; None if no leg can swing, if no state repeats
    within ``cycles`` cycles or if the cycle does not walk forward."""
    feet = {i: rounded(p) for i, p in start.items()}
    k = 0
    n = len(order)
    phases: list[Phase] = []
    seen: dict[tuple[object, ...], int] = {}
    for _ in range(cycles * n):
        state = (k, *sorted(feet.items()))
        if state in seen:
            first = seen[state]
            cycle = phases[first:]
            travel = -sum(p.s[0] + p.w[0] for p in cycle)
            if travel <= 0:
                return None
            return ShiftPlan(tuple(order), tuple(phases[:first]), tuple(cycle),
                             min(p.margin for p in phases), travel, "greedy")
        seen[state] = len(phases)
        plan = next_plan(centres, feet, order, k, radius, mirror=mirror)
        if plan is None:
            return None
        k, s, w, m = plan
        j = order[k]
        land = rounded(landing(centres, step(feet, Phase(j, s, w, (0.0, 0.0)))[1], order, j,
                               radius))
        p = Phase(j, s, w, land, m)
        feet = step(feet, p)[1]
        phases.append(p)
        k = (k + 1) % n
    return None


_GREEDY: dict[tuple[object, ...], ShiftPlan | None] = {}


def greedy_plan(centres: Sequence[Vec2], legs: Sequence[int],
                radius: float) -> ShiftPlan | None:
    """The order of swings whose greedy walk (:func:`simulate`, from every foot at its lift-off
    point: where the start-up puts them, on the ground) travels furthest per cycle, as a plan
    (its margins :func:`~hexotica.control.shift_plan.replay`'s); every order is also tried as
    the mirror image of the other side's (the greedy choices are not mirror-symmetric); None if
    none walks. Cached per geometry and legs."""
    key = (tuple(map(tuple, centres)), tuple(legs), radius)
    if key in _GREEDY:
        return _GREEDY[key]
    legs = list(legs)
    best: ShiftPlan | None = None
    if len(legs) >= 4:
        start = start_feet(centres, legs, radius)

        def image(i: int) -> int:  # the leg on the other side
            x, y = centres[i]
            return min(range(len(centres)), key=lambda j: math.dist(centres[j], (x, -y)))

        for mirror in (False, True):
            # the mirror's orders start with the leg whose image starts the plain ones: the
            # walk of a leg lost on one side is then exactly the image of the other side's
            first = sorted(legs, key=image) if mirror else legs
            for rest in itertools.permutations(first[1:]):
                got = simulate(centres, [first[0], *rest], radius, start, mirror=mirror)
                if got is not None and (best is None or got.travel > best.travel + 1e-9):
                    best = got
    if best is not None:
        best = replay(best, centres, radius)[0]
    _GREEDY[key] = best
    return best


def plan_for(centres: Sequence[Vec2], legs: Sequence[int], radius: float,
             heading: str = "forward") -> ShiftPlan | None:
    """The shifting wave's plan over ``legs`` walking ``heading`` (one of
    :data:`~hexotica.control.shift_plan.HEADINGS`): forward, the packaged table's for the
    packaged robot description (:func:`~hexotica.control.shift_plan.tabulated`), else
    :func:`greedy_plan`; backward, the front-to-back image of the forward plan of the legs'
    front-to-back images (:func:`~hexotica.control.shift_plan.reversed_plan`); left or right,
    the table's (None for another geometry)."""
    if heading == "backward":
        def back(i: int) -> int:
            x, y = centres[i]
            return min(range(len(centres)), key=lambda j: math.dist(centres[j], (-x, y)))
        ahead = plan_for(centres, sorted(back(i) for i in legs), radius)
        return None if ahead is None else reversed_plan(ahead, centres, radius)
    found, plan = tabulated(centres, legs, radius, heading)
    if found or heading != "forward":
        return plan
    return greedy_plan(centres, legs, radius)


#: the stance feet move this fast while a leg swings, at most (mm/s)
SWING_TRAVEL_SPEED = 60.0


class ShiftWave(GaitBase):
    """The shifting wave over the legs of ``order`` (the others are out of service), walking
    ``plan`` phase by phase (:class:`~hexotica.control.shift_plan.ShiftPlan`, in track indices;
    the module docstring). ``desc`` and ``ids`` (in track order) give the feet's geometry,
    ``rate`` the gait ticks per second. It walks forward at its own pace (the shift at
    :data:`SHIFT_SPEED`, the swing as fast as the wire allows): ``speed`` sets nothing."""

    name = "wave"
    #: the master's steering leaves it alone: it moves the stance feet itself
    steered = False
    timeout_phases = 6.0

    def __init__(self, legs: Sequence[LegProxy], speed: float = 15.0, *,
                 paths: Paths | None = None, order: Sequence[tuple[object, object]],
                 desc: RobotDescription, ids: Sequence[LegId],
                 plan: ShiftPlan, rate: float = 50.0) -> None:
        self._legs_walking = len(order)
        super().__init__(legs, speed, paths=paths)
        self.order = [self.track(m, s) for m, s in order]  # type: ignore[arg-type]
        for t in self.tracks:
            t.enabled = t in self.order
        self.phases_per_cycle = len(self.order)
        self.name = f"wave ({len(self.order)} legs, shifting)"
        self.desc, self.ids = desc, list(ids)
        self.centres: list[Vec2] = [body.stance_centre(desc, i)[:2] for i in self.ids]
        p = desc.leg.via_points
        self.radius = 0.5 * math.dist(p[TOUCH_DOWN][:2], p[LIFT_OFF][:2])
        self.tick_s = 1.0 / rate
        self.plan = plan
        #: where the start-up puts every foot (the plan's start): lift-off, or touch-down for a
        #: plan that walks backwards
        self.start_via = TOUCH_DOWN if plan.front else LIFT_OFF
        self._n = 0  # the phase of the plan walking (or next)
        self._land: Vec2 = (0.0, 0.0)
        self.phase: int | None = None
        self._stage = "plan"
        self._k = 0
        self._ndx = -1
        self.feet: dict[int, Vec2] = {}
        self._moving: dict[int, Segment] = {}
        self._w: Vec2 = (0.0, 0.0)
        #: the least planned margin so far (m), and the shifts sent
        self.least_margin = math.inf
        self.shifts = 0

    def tune(self, speed: float) -> None:
        p = self.paths
        self.stance_speed = foot_speed(SHIFT_SPEED)
        self.swing_speed = self.air_speed = foot_speed(255.0)
        self.nominal_phase = p.swing / (self.air_speed / 1000.0) + \
            PER_PHASE / (SHIFT_SPEED / 1000.0)
        self.speed_ratio = self.air_speed / max(speed, 1.0)

    @property
    def max_speed(self) -> float:
        return 255.0

    def start_positions(self) -> dict[int, int]:
        """Every foot at lift-off (touch-down, walking backwards: :attr:`start_via`): from
        where a drain leaves the feet (touch-down or lift-off) the start-up gets there on the
        ground (a stance push), no leg is lifted unshifted."""
        return {t.index: self.start_via for t in self.order}

    def adopt(self, tracks: Sequence[LegTrack]) -> None:
        """As every gait, but every foot is pushed along the ground to its start (:attr:`
        start_via`, DIRN 0 first), even one the steering stopped short there: the model starts
        where the plan does."""
        super().adopt(tracks)
        assert self._reposition is not None
        for t in self.order:  # on the ground: a stance push, never a lift
            self._reposition[t.index] = [self.start_via]
            t.alpha = 0.0

    async def drain_step(self) -> bool:
        """As every gait, but a phase under way is walked to its end as planned first (its
        shift and swing, the stance feet stopped where the plan has them), unless one of its
        legs was taken out meanwhile."""
        if (self.phase is not None and self.phase >= 0 and self._stage != "plan"
                and all(t.enabled for t in self.order)):
            await self.handler()
            return False
        return await super().drain_step()

    async def send(self, track: LegTrack, via: int, speed: float) -> None:
        if track.alpha_sent != 0.0 and via == self.start_via:
            await track.leg.dirn(0.0)
            track.alpha_sent = 0.0
        await super().send(track, via, speed)

    def started(self) -> None:
        self.phase = 0
        self._stage = "plan"
        self._k = self._n = 0
        for t in self.order:
            via = t.reported if t.reported in (TOUCH_DOWN, LIFT_OFF) else self.start_via
            self.feet[t.index] = rounded(self._via(t, via))
        self.begin_phase()

    def _via(self, t: LegTrack, via: int) -> Vec2:
        x, y, _ = body.via_point(self.desc, self.ids[t.index], via, t.alpha_sent)
        return (x, y)

    async def _move(self, t: LegTrack, via: int, speed: float,
                    heading: float | None = None) -> None:
        """MOVE_LEG, logged with the body's direction of travel over the foot (``heading``,
        for a stance segment: the odometer's; else the direction last sent)."""
        wire = foot_speed(speed)
        await t.leg.move(via, wire)
        t.via, t.speed, t.reached = via, wire, False
        t.sent_at = self.now()
        self.log.add(t.sent_at, t.index, "move", via, wire,
                     t.alpha_sent if heading is None else heading)

    async def _dirn(self, t: LegTrack, alpha: float) -> None:
        if abs(body.wrap(alpha - t.alpha_sent)) > 2e-4:
            await t.leg.dirn(alpha)
            t.alpha_sent = alpha

    async def _push(self, tracks: Sequence[LegTrack], d: Vec2, speed: float) -> None:
        """Every foot of ``tracks`` along ``d`` (m, body frame) at ``speed`` (m/s): DIRN puts the
        lift-off point on its line, MOVE_LEG starts it; :meth:`_halt` ends it."""
        dist = math.hypot(*d)
        if dist < 1e-4:
            return
        u = (d[0] / dist, d[1] / dist)
        for t in tracks:
            p, c = self.feet[t.index], self.centres[t.index]
            q = (p[0] - c[0], p[1] - c[1])
            lam = max(ray_exit(q, u, self.radius), 1e-4)
            ex, ey = q[0] + lam * u[0], q[1] + lam * u[1]
            await self._dirn(t, math.atan2(-ey, -ex))
            await self._move(t, LIFT_OFF, speed * 1000.0, math.atan2(-u[1], -u[0]))
            self._moving[t.index] = Segment(p, u, foot_speed(speed * 1000.0) / 1000.0,
                                             self.now(), min(dist, lam))

    async def _halt(self, due: float) -> None:
        """STOP_LEG to every foot whose segment ends before ``due``; the model moves it."""
        for i, seg in list(self._moving.items()):
            if seg.t_end > due:
                continue
            t = self.tracks[i]
            await t.leg.stop()
            now = self.now()
            # the plan's end (the foot is within half a tick's travel of it): the model stays
            # the plan's, which simulate() checked
            self.feet[i] = rounded(seg.at(math.inf))
            t.reached, t.reported, t.reported_at = True, LIFT_OFF, now
            self.log.add(now, i, "reached", LIFT_OFF)
            del self._moving[i]

    async def handler(self) -> None:
        """One step of the gait (the module docstring): the plan's phases in turn; raises
        :class:`~hexotica.control.gait.StepTimeout` on an overrun."""
        self.calls += 1
        if self.phase is None:
            for t in self.order:  # on the ground to the start (DIRN 0: the plan's start)
                await self._dirn(t, 0.0)
                await self._move(t, self.start_via, self.air_speed)
            self.phase = -1
            return
        if self.phase == -1:
            if await self.group_in_position(self.order):
                self.started()
            return
        now = self.now()
        if self._stage == "plan":
            ph = self.plan.phase(self._n)
            self._k = next(k for k, t in enumerate(self.order) if t.index == ph.leg)
            s, self._w, self._land = ph.s, ph.w, ph.land
            self.least_margin = min(self.least_margin, ph.margin)
            self.phase = self._k
            self.begin_phase()
            self.shifts += 1
            await self._push(self.order, s, SHIFT_SPEED / 1000.0)
            self._stage = "shift"
        if self._stage == "shift":
            await self._halt(now + 0.5 * self.tick_s)
            if self._moving:
                return
            swing = self.order[self._k]
            self._ndx = 0
            await self._move(swing, RAISED_BEHIND, self.air_speed)
            stay = [t for t in self.order if t is not swing]
            span = self.paths.swing / (self.air_speed / 1000.0)
            speed = min(SWING_TRAVEL_SPEED / 1000.0, math.hypot(*self._w) / span)
            if speed > 0:
                await self._push(stay, self._w, speed)
            self._stage = "swing"
            return
        swing = self.order[self._k]
        await self._halt(now + 0.5 * self.tick_s)
        if await self.poll(swing):
            if self._ndx == 0:
                land, c = self._land, self.centres[swing.index]
                await self._dirn(swing, math.atan2(land[1] - c[1], land[0] - c[0]))
                self._ndx = 1
                await self._move(swing, RAISED_AHEAD, self.air_speed)
            elif self._ndx == 1:
                self._ndx = 2
                await self._move(swing, TOUCH_DOWN, self.air_speed)
            elif self._ndx == 2:
                self._ndx = 3
                self.feet[swing.index] = self._land
        if self._ndx == 3 and not self._moving:
            # down, and the others' travel done (as planned: the next plan starts from it)
            self.steps += 1
            self._n += 1
            self._stage = "plan"
            return
        await self.check_timeout([swing], self._k)
