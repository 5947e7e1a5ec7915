r"""The shifting wave's plans: what a walk does phase by phase, checked, found, and tabulated.

Theory of operation
-------------------
A :class:`ShiftPlan` is the whole nominal walk of the shifting wave (:mod:`hexotica.control.
shift`) over some legs: a start-up ``prefix`` of phases walked once, then a ``cycle`` walked
over and over. A :class:`Phase` says which leg swings, the shift ``s`` every foot down makes
before it lifts, the travel ``w`` the others make while it is in the air (m, body frame, the
feet's motion: the body moves by the opposite) and where it lands (body frame). The plan starts
from every foot at its lift-off point, the back of its stroke circle (where the start-up puts
them on the ground). :func:`replay` walks a plan on the master's model (every foot rounded to
the micrometre, as the gait keeps it) and measures it exactly: the least static margin over
the legs down at both ends of every segment (the margin of a point moving along a line inside
a convex polygon is concave: the ends are the worst), and the furthest any foot gets from its
circle's centre. The gait walks the same model, so it walks the plan that was checked.

:func:`optimal_plan` finds the plan that walks furthest per cycle (less the time its shifts
cost), straight ahead (a cycle carries the body no distance sideways), for each order of
swings, as a sequence of linear programs: the feet's offsets from their centres are affine in
the phases' ``s``, ``w`` and landing angles, the circles are polygons inside them, and the
margin over each edge of the support (the hull of the centres of the legs down) is linearised
about the last solution (``a x b / |b - a|``, bilinear in the two feet's offsets), solved again
until it settles; :func:`replay` then checks the exact margin. It needs
SciPy (``linprog``) and takes seconds, so it runs offline: the plans for the packaged robot
description are tabulated in ``data/shift_plans.json`` (``python -m hexotica.control.
shift_plan`` writes it; a test recomputes it), and :func:`tabulated` looks them up.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np

from hexotica.control.stability import hull_indices

Vec2 = tuple[float, float]

#: the static margin (m) a plan keeps in the master's model, with one leg lost and with two
#: (the ground truth measured above 1.5 cm and 1 cm: docs/faults.md)
MARGIN_ONE, MARGIN_TWO = 0.019, 0.0135
#: the longest travel of the stance feet while a leg swings (m): 60 mm/s over the swing
WMAX = 0.025
#: the circle's polygon (sides) and how far inside the circle it keeps the feet (m)
SIDES, INSET = 24, 1e-5
#: the linearised margins are solved again this many times
ROUNDS = 8
#: how far a landing angle may move per round (rad)
TRUST = 0.25
#: the time the shifts cost, as travel (m of walk per m of shift): the walk's speed over the
#: shift's (about 21 mm/s over 60 mm/s: shift.SHIFT_SPEED)
SHIFT_COST = 0.35
#: the table of plans for the packaged robot description
TABLE = "data/shift_plans.json"
#: the headings a plan walks, as unit vectors of the body's motion (body frame)
HEADINGS = {"forward": (1.0, 0.0), "backward": (-1.0, 0.0), "left": (0.0, 1.0),
            "right": (0.0, -1.0)}
#: the headings the linear programs are run for (the others are images of these)
SOLVED = ("forward", "left")


@dataclass(frozen=True)
class Phase:
    """One phase of a plan (the module docstring): leg ``leg`` swings; the least margin
    ``margin`` (m) is :func:`replay`'s."""

    leg: int
    s: Vec2
    w: Vec2
    land: Vec2
    margin: float = math.inf


@dataclass(frozen=True)
class ShiftPlan:
    """A walk of the shifting wave over ``legs`` (the module docstring): ``margin`` the least
    over it, ``travel`` (m) per cycle, ``how`` it was found."""

    legs: tuple[int, ...]
    prefix: tuple[Phase, ...]
    cycle: tuple[Phase, ...]
    margin: float
    travel: float
    how: str
    #: the plan starts from every foot at the front of its circle (touch-down), not the back
    front: bool = False
    #: where it walks the body: one of :data:`HEADINGS`
    heading: str = "forward"

    def phase(self, n: int) -> Phase:
        """The ``n``-th phase walked (from 0)."""
        if n < len(self.prefix):
            return self.prefix[n]
        return self.cycle[(n - len(self.prefix)) % len(self.cycle)]

    @property
    def order(self) -> list[int]:
        """The legs in the order the cycle first swings them (then any it does not)."""
        return list(dict.fromkeys([*(p.leg for p in self.cycle), *self.legs]))

    def to_json(self) -> dict[str, Any]:
        def ph(p: Phase) -> list[Any]:
            return [p.leg, list(p.s), list(p.w), list(p.land)]
        doc = {"legs": list(self.legs), "prefix": [ph(p) for p in self.prefix],
               "cycle": [ph(p) for p in self.cycle], "how": self.how}
        return doc if self.heading == "forward" else doc | {"heading": self.heading}

    def with_margins(self, prefix: Sequence[Phase], cycle: Sequence[Phase], margin: float,
                     travel: float) -> ShiftPlan:
        return ShiftPlan(self.legs, tuple(prefix), tuple(cycle), margin, travel, self.how,
                         self.front, self.heading)


def rounded(p: Vec2) -> Vec2:
    """A model position to the micrometre: the gait's model and :func:`replay` agree on it
    exactly."""
    return (round(p[0], 6), round(p[1], 6))


def support_margin(feet: Sequence[Vec2]) -> float:
    """The margin (m) of the body's centre over ``feet``: the least signed distance to the
    edge lines of their hull (exact inside, negative outside; -inf under three feet)."""
    hull = [feet[k] for k in hull_indices(feet)]
    if len(hull) < 3:
        return -math.inf
    return min(((bx - ax) * -ay - (by - ay) * -ax) / math.hypot(bx - ax, by - ay)
               for (ax, ay), (bx, by) in zip(hull, hull[1:] + hull[:1], strict=True))


def start_feet(centres: Sequence[Vec2], legs: Sequence[int], radius: float,
               front: bool = False) -> dict[int, Vec2]:
    """Every foot at its lift-off point, the back of its circle (where a plan starts), or at
    its touch-down point, the front (``front``: a reversed plan's start)."""
    dx = radius if front else -radius
    return {i: rounded((centres[i][0] + dx, centres[i][1])) for i in legs}


def step(feet: dict[int, Vec2], p: Phase) -> tuple[dict[int, Vec2], dict[int, Vec2]]:
    """The feet after ``p``'s shift, and after its swing (``p.leg`` landed)."""
    shifted = {i: rounded((x + p.s[0], y + p.s[1])) for i, (x, y) in feet.items()}
    after = {i: rounded((x + p.w[0], y + p.w[1])) for i, (x, y) in shifted.items()}
    after[p.leg] = rounded(p.land)
    return shifted, after


def drift(plan: ShiftPlan) -> float:
    """How far (m) a cycle of ``plan`` carries the body across its heading (to its left)."""
    hx, hy = HEADINGS[plan.heading]
    return -sum((p.s[1] + p.w[1]) * hx - (p.s[0] + p.w[0]) * hy for p in plan.cycle)


def along(plan: ShiftPlan) -> float:
    """How far (m) a cycle of ``plan`` carries the body along its heading."""
    hx, hy = HEADINGS[plan.heading]
    return -sum((p.s[0] + p.w[0]) * hx + (p.s[1] + p.w[1]) * hy for p in plan.cycle)


def replay(plan: ShiftPlan, centres: Sequence[Vec2], radius: float,
           cycles: int = 2) -> tuple[ShiftPlan, float]:
    """``plan`` with every phase's exact least margin (and the plan's: over the prefix and
    ``cycles`` cycles), and how far (m) any foot got from its centre, walked from
    :func:`start_feet`."""
    feet = start_feet(centres, plan.legs, radius, plan.front)
    reach = 0.0
    out: list[Phase] = []
    n = len(plan.prefix) + cycles * len(plan.cycle)
    for k in range(n):
        p = plan.phase(k)
        shifted, after = step(feet, p)
        stay = [i for i in plan.legs if i != p.leg]
        m = min(support_margin([shifted[i] for i in stay]),
                support_margin([after[i] for i in stay]))
        reach = max(reach, *(math.dist(shifted[i], centres[i]) for i in plan.legs),
                    *(math.dist(after[i], centres[i]) for i in stay))
        out.append(Phase(p.leg, p.s, p.w, p.land, m))
        feet = after
    prefix = tuple(out[:len(plan.prefix)])
    cycle = tuple(out[len(plan.prefix):len(plan.prefix) + len(plan.cycle)])
    tail = out[len(plan.prefix) + len(plan.cycle):]
    cycle = tuple(Phase(p.leg, p.s, p.w, p.land, min(p.margin, q.margin))
                  for p, q in zip(cycle, tail, strict=False)) + cycle[len(tail):]
    margin = min(p.margin for p in out)
    travel = -sum(p.s[0] + p.w[0] for p in plan.cycle)
    return plan.with_margins(prefix, cycle, margin, travel), reach


# -- the linear programs ------------------------------------------------------------------------

class _Affine:
    """A 2-vector affine in the program's variables: ``c + M x``."""

    __slots__ = ("c", "m")

    def __init__(self, c: np.ndarray, m: np.ndarray) -> None:
        self.c, self.m = c, m

    def __add__(self, other: _Affine) -> _Affine:
        return _Affine(self.c + other.c, self.m + other.m)

    def value(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(self.c + self.m @ x)


def _solve(seq: Sequence[int], legs: Sequence[int], centres: Sequence[Vec2], radius: float,
           margin: float, theta0: float, heading: Vec2) -> tuple[float, np.ndarray] | None:
    """The linearised programs (the module docstring) for the swings ``seq``: one start-up
    cycle from :func:`start_feet`, then the periodic cycle. Variables per phase: s (2), w (2),
    the landing angle (1), and the shift's cost (2, >= |s_x|, |s_y|); phases 0..P-1 are the
    start-up's, P..2P-1 the cycle's; the body walks along unit ``heading``. Returns (the
    objective, x), or None if infeasible."""
    from scipy.optimize import linprog  # type: ignore[import-untyped]  # offline only

    p_n = len(seq)
    n_ph = 2 * p_n
    nv = 7 * n_ph
    theta = [theta0] * n_ph
    dirs = np.array([(math.cos(2 * math.pi * q / SIDES), math.sin(2 * math.pi * q / SIDES))
                     for q in range(SIDES)])
    rin = radius * math.cos(math.pi / SIDES) - INSET
    zero = np.zeros(2)

    def var(k: int, at: int) -> _Affine:
        m = np.zeros((2, nv))
        m[0, 7 * k + at], m[1, 7 * k + at + 1] = 1.0, 1.0
        return _Affine(zero, m)

    def land(k: int) -> _Affine:
        t = theta[k]
        u, d = np.array([math.cos(t), math.sin(t)]), np.array([-math.sin(t), math.cos(t)])
        m = np.zeros((2, nv))
        m[:, 7 * k + 4] = radius * d
        return _Affine(radius * u - radius * d * t, m)

    def offset(i: int, k: int, periodic: bool | None = None) -> _Affine:
        """Leg i's offset from its centre at the start of phase k (of the cycle, wrapped onto
        itself, from phase P on; else of the start-up)."""
        periodic = k >= p_n if periodic is None else periodic
        total = _Affine(zero, np.zeros((2, nv)))
        q = k - 1
        while True:
            if periodic and q < p_n:
                q += p_n  # the cycle wraps onto itself
            if not periodic and q < 0:
                return total + _Affine(np.array([-radius, 0.0]), np.zeros((2, nv)))
            if seq[q % p_n] == i:
                return total + land(q)
            total = total + var(q, 0) + var(q, 2)
            q -= 1

    x_prev: np.ndarray | None = None
    result = None
    for _ in range(ROUNDS):
        rows: list[np.ndarray] = []
        rhs: list[float] = []
        eq_rows: list[np.ndarray] = []
        eq_rhs: list[float] = []

        def inside(e: _Affine, limit: float, rows: list[np.ndarray] = rows,
                   rhs: list[float] = rhs) -> None:
            for d in dirs:
                rows.append(d @ e.m)
                rhs.append(limit - float(d @ e.c))

        for k in range(n_ph):
            j = seq[k % p_n]
            stay = [i for i in legs if i != j]
            shifted = {i: offset(i, k) + var(k, 0) for i in legs}
            after = {i: shifted[i] + var(k, 2) for i in stay}
            for i in legs:
                inside(shifted[i], rin)
            for i in stay:
                inside(after[i], rin)
            inside(var(k, 2), WMAX)
            hull = [stay[h] for h in hull_indices([centres[i] for i in stay])]
            if len(hull) < 3:
                return None
            for feet in (shifted, after):
                for a, b in zip(hull, hull[1:] + hull[:1], strict=True):
                    ea, eb = feet[a], feet[b]
                    ca, cb = np.array(centres[a]), np.array(centres[b])
                    a0 = zero if x_prev is None else ea.value(x_prev)
                    b0 = zero if x_prev is None else eb.value(x_prev)
                    length = float(np.linalg.norm(cb + b0 - ca - a0))
                    # (ca + al) x (cb + be) ~ ca x cb + ca x be + al x cb + a0 x be + al x b0
                    #                         - a0 x b0, kept >= margin * length
                    coef_b = np.array([-(ca[1] + a0[1]), ca[0] + a0[0]])
                    coef_a = np.array([cb[1] + b0[1], -(cb[0] + b0[0])])
                    const = float(ca[0] * cb[1] - ca[1] * cb[0]
                                  - (a0[0] * b0[1] - a0[1] * b0[0]))
                    rows.append(-(coef_a @ ea.m + coef_b @ eb.m))
                    rhs.append(const - margin * length + float(coef_a @ ea.c + coef_b @ eb.c))
            # the shift's cost: c >= |s|, per axis
            for ax in (0, 1):
                for sign in (1.0, -1.0):
                    row = np.zeros(nv)
                    row[7 * k + ax], row[7 * k + 5 + ax] = sign, -1.0
                    rows.append(row)
                    rhs.append(0.0)
        # the start-up ends where the cycle starts
        for i in legs:
            diff = offset(i, p_n, periodic=False)
            per = offset(i, p_n)
            for ax in (0, 1):
                eq_rows.append(diff.m[ax] - per.m[ax])
                eq_rhs.append(float(per.c[ax] - diff.c[ax]))
        # the cycle walks straight along the heading: no travel across it
        row = np.zeros(nv)
        for k in range(p_n, n_ph):
            row[7 * k] = row[7 * k + 2] = -heading[1]
            row[7 * k + 1] = row[7 * k + 3] = heading[0]
        eq_rows.append(row)
        eq_rhs.append(0.0)
        cost = np.zeros(nv)
        for k in range(n_ph):
            w = 1.0 if k >= p_n else 0.1
            for ax in (0, 1):  # the feet's travel against the heading: the body's along it
                cost[7 * k + ax] += w * heading[ax]
                cost[7 * k + 2 + ax] += w * heading[ax]
            cost[7 * k + 5] += w * SHIFT_COST
            cost[7 * k + 6] += w * SHIFT_COST
        bounds = []
        for k in range(n_ph):
            bounds += [(-2 * radius, 2 * radius)] * 4 + [(theta[k] - TRUST, theta[k] + TRUST)]
            bounds += [(0.0, 4 * radius)] * 2
        got = linprog(cost, A_ub=np.array(rows), b_ub=np.array(rhs), A_eq=np.array(eq_rows),
                      b_eq=np.array(eq_rhs), bounds=bounds, method="highs")
        if got.status != 0:
            return result
        settled = x_prev is not None and float(np.max(np.abs(got.x - x_prev))) < 1e-7
        x_prev = got.x
        theta = [float(got.x[7 * k + 4]) for k in range(n_ph)]
        result = (-float(got.fun), got.x)
        if settled:
            break
    return result


def _plan_of(seq: Sequence[int], legs: Sequence[int], centres: Sequence[Vec2], radius: float,
             x: np.ndarray, how: str, heading: str) -> ShiftPlan:
    p_n = len(seq)
    phases = []
    for k in range(2 * p_n):
        j = seq[k % p_n]
        s, w, t = x[7 * k:7 * k + 2], x[7 * k + 2:7 * k + 4], float(x[7 * k + 4])

        def clean(v: np.ndarray) -> Vec2:
            got = rounded((float(v[0]), float(v[1])))
            return (0.0, 0.0) if math.hypot(*got) < 1e-4 else got
        c = centres[j]
        phases.append(Phase(j, clean(s), clean(w),
                            rounded((c[0] + radius * math.cos(t), c[1] + radius * math.sin(t)))))
    return ShiftPlan(tuple(legs), tuple(phases[:p_n]), tuple(phases[p_n:]), 0.0, 0.0, how,
                     heading=heading)


#: the landing angles the linearised programs start from (rad)
THETA0 = (0.0, 0.5, -0.5)


def optimal_plan(centres: Sequence[Vec2], legs: Sequence[int], radius: float, margin: float,
                 only: tuple[Sequence[int], float] | None = None,
                 heading: str = "forward") -> ShiftPlan | None:
    """The plan (the module docstring) whose cycle walks furthest less its shifts' cost, over
    every order of swings (the first leg fixed) and start of the landing angles (or ``only``
    that order and start: how the plan's ``how`` says it was found), keeping ``margin`` exactly
    (:func:`replay`) and every foot inside its circle, walking ``heading`` (the landing
    angles start turned to it); None if no order has one."""
    legs = list(legs)
    best: tuple[float, ShiftPlan] | None = None
    tries = [([legs[0], *rest], theta0) for rest in itertools.permutations(legs[1:])
             for theta0 in THETA0] if only is None else [(list(only[0]), only[1])]
    h = HEADINGS[heading]
    turn = math.atan2(h[1], h[0])
    for seq, theta0 in tries:
        got = _solve(seq, legs, centres, radius, margin + 0.0005, theta0 + turn, h)
        if got is None:
            continue
        how = f"lp {','.join(map(str, seq))} {theta0:g}"
        if heading != "forward":
            how = f"lp-{heading} {how[3:]}"
        plan, reach = replay(_plan_of(seq, legs, centres, radius, got[1], how, heading), centres,
                             radius)
        if plan.margin < margin or reach > radius + 2e-6 or along(plan) <= 0:
            continue
        if best is None or got[0] > best[0] + 1e-9:
            best = (got[0], plan)
    return None if best is None else best[1]


# -- the table ----------------------------------------------------------------------------------

def _key(legs: Sequence[int]) -> str:
    return ",".join(str(i) for i in sorted(legs))


def image(centres: Sequence[Vec2], i: int) -> int:
    """The leg whose centre is nearest leg ``i``'s mirrored left for right."""
    x, y = centres[i]
    return min(range(len(centres)), key=lambda j: math.dist(centres[j], (x, -y)))


def reversed_plan(plan: ShiftPlan, centres: Sequence[Vec2], radius: float) -> ShiftPlan:
    """``plan``'s front-to-back image (the leg whose centre is nearest each leg's mirrored
    front for back, every vector's x turned round, the start at the other end of the circles):
    a plan that walks backwards (measured again: :func:`replay`)."""
    def back(i: int) -> int:
        x, y = centres[i]
        return min(range(len(centres)), key=lambda j: math.dist(centres[j], (-x, y)))

    def ph(p: Phase) -> Phase:
        return Phase(back(p.leg), (-p.s[0], p.s[1]), (-p.w[0], p.w[1]), (-p.land[0], p.land[1]))
    legs = tuple(sorted(back(i) for i in plan.legs))
    turned = {"forward": "backward", "backward": "forward"}.get(plan.heading, plan.heading)
    out = ShiftPlan(legs, tuple(map(ph, plan.prefix)), tuple(map(ph, plan.cycle)), 0.0, 0.0,
                    f"{plan.how} reversed", not plan.front, turned)
    return replay(out, centres, radius)[0]


def mirrored(plan: ShiftPlan, centres: Sequence[Vec2], radius: float) -> ShiftPlan:
    """``plan``'s mirror image, left for right (measured again: :func:`replay`)."""
    def ph(p: Phase) -> Phase:
        return Phase(image(centres, p.leg), (p.s[0], -p.s[1]), (p.w[0], -p.w[1]),
                     (p.land[0], -p.land[1]))
    legs = tuple(sorted(image(centres, i) for i in plan.legs))
    turned = {"left": "right", "right": "left"}.get(plan.heading, plan.heading)
    out = ShiftPlan(legs, tuple(map(ph, plan.prefix)), tuple(map(ph, plan.cycle)), 0.0, 0.0,
                    f"{plan.how} mirrored", plan.front, turned)
    return replay(out, centres, radius)[0]


def recompute(centres: Sequence[Vec2], radius: float, how: str, margin: float) -> ShiftPlan | None:
    """The plan a table's entry says how it was found (``lp[-HEADING] ORDER THETA0
    [mirrored]``)."""
    method, seq, theta0, *mirror = how.split()
    order = [int(i) for i in seq.split(",")]
    heading = method[3:] or "forward"
    plan = optimal_plan(centres, sorted(order), radius, margin, only=(order, float(theta0)),
                        heading=heading)
    return plan if plan is None or not mirror else mirrored(plan, centres, radius)


def build_table(centres: Sequence[Vec2], radius: float,
                headings: Sequence[str] = SOLVED) -> dict[str, Any]:
    """Every plan for one and two lost legs of six, for the geometry ``centres``, ``radius``
    (None where none walks), per heading of ``headings`` (``plans``: forward): the table
    :func:`tabulated` reads. A set of legs walks the better of its own plan and the mirror
    image of its image's (the programs' choices are not mirror-symmetric: one side may find a
    plan the other does not); walking left, the mirror image is a walk to the right (a plan of
    its own is not tabulated: :func:`tabulated` mirrors the left one)."""
    n = len(centres)
    out: dict[str, Any] = {"centres": [list(c) for c in centres], "radius": radius}
    for heading in headings:
        found: dict[str, ShiftPlan | None] = {}
        for lost in [*itertools.combinations(range(n), 1),
                     *itertools.combinations(range(n), 2)]:
            legs = [i for i in range(n) if i not in lost]
            margin = MARGIN_ONE if len(lost) == 1 else MARGIN_TWO
            plan = found[_key(legs)] = optimal_plan(centres, legs, radius, margin,
                                                    heading=heading)
            print(f"{heading}, lost {lost}: {'none' if plan is None else plan.how}", flush=True)
        plans: dict[str, Any] = {}
        for key, plan in found.items():
            other = found[_key([image(centres, int(i)) for i in key.split(",")])]
            if heading == "forward" and other is not None and (
                    plan is None or along(other) > along(plan) + 1e-9):
                plan = mirrored(other, centres, radius)
            plans[key] = None if plan is None else plan.to_json()
        out["plans" if heading == "forward" else heading] = plans
    return out


def from_json(doc: dict[str, Any], centres: Sequence[Vec2], radius: float) -> ShiftPlan:
    """A plan of the table, measured again (:func:`replay`)."""
    def ph(v: list[Any]) -> Phase:
        return Phase(int(v[0]), (float(v[1][0]), float(v[1][1])),
                     (float(v[2][0]), float(v[2][1])), (float(v[3][0]), float(v[3][1])))
    plan = ShiftPlan(tuple(doc["legs"]), tuple(ph(v) for v in doc["prefix"]),
                     tuple(ph(v) for v in doc["cycle"]), 0.0, 0.0, str(doc["how"]),
                     heading=str(doc.get("heading", "forward")))
    return replay(plan, centres, radius)[0]


_TABLE: dict[str, Any] | None = None


def tabulated(centres: Sequence[Vec2], legs: Sequence[int], radius: float,
              heading: str = "forward") -> tuple[bool, ShiftPlan | None]:
    """Whether the packaged table is for this geometry and has an entry for ``legs`` walking
    ``heading`` (forward, left, or right: the mirror image of the left plan of the legs'
    images), and its plan for them (None: none walks)."""
    global _TABLE
    if _TABLE is None:
        _TABLE = json.loads(resources.files("hexotica").joinpath(TABLE).read_text("utf-8"))
    table = _TABLE
    same = (len(table["centres"]) == len(centres) and abs(table["radius"] - radius) < 1e-9
            and all(math.dist(a, b) < 1e-9 for a, b in zip(table["centres"], centres,
                                                              strict=True)))
    if heading == "right":
        found, left = tabulated(centres, [image(centres, i) for i in legs], radius, "left")
        return found, None if left is None else mirrored(left, centres, radius)
    section = table.get("plans" if heading == "forward" else heading, {})
    key = _key(legs)
    if not same or key not in section:
        return False, None
    doc = section[key]
    return True, None if doc is None else from_json(doc, centres, radius)


def main() -> None:
    """Write the packaged robot description's table (``python -m hexotica.control.
    shift_plan``)."""
    from pathlib import Path

    from hexotica.control import body, description

    desc = description.load()
    ids = [leg for spec in desc.slaves for leg in spec.legs]
    centres = [body.stance_centre(desc, i)[:2] for i in ids]
    p = desc.leg.via_points
    from hexotica.control.gait import LIFT_OFF, TOUCH_DOWN
    radius = 0.5 * math.dist(p[TOUCH_DOWN][:2], p[LIFT_OFF][:2])
    table = build_table(centres, radius)
    path = Path(__file__).resolve().parent.parent / TABLE
    path.write_text(json.dumps(table, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {path}: {sum(v is not None for v in table['plans'].values())} plans")


if __name__ == "__main__":
    main()
