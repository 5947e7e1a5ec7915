"""Static stability: the margin of the centre of mass inside the feet's support polygon.

A body standing still on rigid legs does not tip over while the ground projection of its
centre of mass lies inside the convex hull of the feet on the ground (the support polygon).
The *static stability margin* is the distance from that point to the polygon's nearest edge:
positive inside, negative outside (it would have fallen), and negative with fewer than three
feet down, however they stand (two feet give a line, which nothing balances on). The centre of
mass is taken at the body's centre (the legs are light; the project's choice, docs/walk.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Vec2 = tuple[float, float]


def hull_indices(points: Sequence[Vec2]) -> list[int]:
    """Indices of ``points`` on their convex hull, counter-clockwise from the lowest (x, y),
    without collinear points (Andrew's monotone chain); all of them, in that order, when there
    are fewer than three. The package's one convex hull (the live view draws it too)."""
    order = sorted(range(len(points)), key=points.__getitem__)
    if len(order) < 3:
        return order

    def cross(o: int, a: int, b: int) -> float:
        (ox, oy), (ax, ay), (bx, by) = points[o], points[a], points[b]
        return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)

    lower: list[int] = []
    for i in order:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= 0:
            lower.pop()
        lower.append(i)
    upper: list[int] = []
    for i in reversed(order):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= 0:
            upper.pop()
        upper.append(i)
    return lower[:-1] + upper[:-1]


def convex_hull(points: Sequence[Vec2]) -> list[Vec2]:
    """The convex hull of ``points``, counter-clockwise, without collinear or repeated points
    (:func:`hull_indices` of the distinct points)."""
    pts = sorted(set(points))
    return [pts[i] for i in hull_indices(pts)]


def _segment_distance(p: Vec2, a: Vec2, b: Vec2) -> float:
    ax, ay = b[0] - a[0], b[1] - a[1]
    length2 = ax * ax + ay * ay
    t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay)
                                                / length2))
    return math.hypot(p[0] - (a[0] + t * ax), p[1] - (a[1] + t * ay))


def stability_margin(feet: Sequence[Vec2], com: Vec2 = (0.0, 0.0)) -> float:
    """The static stability margin (m) of ``com`` over the feet on the ground ``feet``
    (positions in the same horizontal frame); see the module docstring."""
    hull = convex_hull(feet)
    if not hull:
        return -math.inf
    if len(hull) < 3:
        if len(hull) == 1:
            return -math.dist(com, hull[0])
        return -_segment_distance(com, hull[0], hull[1])
    edges = list(zip(hull, hull[1:] + hull[:1], strict=True))
    inside = all((b[0] - a[0]) * (com[1] - a[1]) - (b[1] - a[1]) * (com[0] - a[0]) >= 0
                 for a, b in edges)
    nearest = min(_segment_distance(com, a, b) for a, b in edges)
    return nearest if inside else -nearest


def wave_order(centres: Sequence[Vec2], legs: Sequence[int], stroke: float,
               samples: int = 4) -> tuple[list[int], float]:
    """The order of swings for a wave gait over ``legs`` (indices into ``centres``, the feet's
    via-point centres in the body frame) that keeps the body statically stable by the widest
    margin, and that margin (m).

    A nominal model of the wave: with ``n`` legs, leg ``order[k]`` swings in phase ``k`` and
    pushes through the other ``n - 1`` phases, its foot going evenly from ``stroke / 2`` ahead of
    its centre to ``stroke / 2`` behind (walking forward); every order is tried (the first leg
    fixed: a rotation of an order is the same gait) at ``samples`` instants of every phase.
    """
    legs = list(legs)
    n = len(legs)
    if n < 3:
        return legs, -math.inf
    best: tuple[list[int], float] = (legs, -math.inf)
    import itertools

    for rest in itertools.permutations(legs[1:]):
        order = [legs[0], *rest]
        worst = math.inf
        for phase in range(n):
            for s in range(samples + 1):
                tau = s / samples
                feet = []
                for k, leg in enumerate(order):
                    if k == phase:
                        continue  # in the air
                    f = (((phase - k - 1) % n) + tau) / (n - 1)
                    cx, cy = centres[leg]
                    feet.append((cx + (0.5 - f) * stroke, cy))
                worst = min(worst, stability_margin(feet))
                if worst <= best[1]:
                    break
            if worst <= best[1]:
                break
        if worst > best[1]:
            best = (order, worst)
    return best
