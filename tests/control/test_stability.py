import math

import pytest

from hexotica.control import body, description
from hexotica.control.stability import convex_hull, stability_margin, wave_order

SQUARE = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]


def test_the_margin_is_the_distance_to_the_nearest_edge_inside_and_negative_outside() -> None:
    assert stability_margin(SQUARE) == pytest.approx(1.0)
    assert stability_margin(SQUARE, (0.5, 0.0)) == pytest.approx(0.5)
    assert stability_margin(SQUARE, (2.0, 0.0)) == pytest.approx(-1.0)


def test_fewer_than_three_feet_never_hold_the_body() -> None:
    assert stability_margin([(1.0, 0.0), (-1.0, 0.0)]) == 0.0 or stability_margin(
        [(1.0, 0.0), (-1.0, 0.0)]) <= 0
    assert stability_margin([(1.0, 1.0), (-1.0, 1.0)]) == pytest.approx(-1.0)
    assert stability_margin([(0.5, 0.0)]) == pytest.approx(-0.5)
    assert stability_margin([]) == -math.inf


def test_the_hull_drops_inner_and_collinear_points() -> None:
    assert sorted(convex_hull([*SQUARE, (0.0, 0.0), (1.0, 0.0)])) == sorted(SQUARE)


def test_a_wave_without_a_middle_leg_stays_stable_and_without_a_corner_leg_it_does_not() -> None:
    desc = description.load()
    ids = [i for s in desc.slaves for i in s.legs]
    names = [f"{i.module.value} {i.side.value}" for i in ids]
    centres = [body.stance_centre(desc, i)[:2] for i in ids]
    stroke = math.dist(desc.leg.via_points[0], desc.leg.via_points[1])
    _, six = wave_order(centres, range(6), stroke)
    assert six > 0.05
    for lost in ("MID LEFT", "MID RIGHT"):
        legs = [i for i, n in enumerate(names) if n != lost]
        order, margin = wave_order(centres, legs, stroke)
        assert sorted(order) == legs
        assert margin > 0.003
    for lost in ("FRONT LEFT", "REAR RIGHT"):
        _, margin = wave_order(centres, [i for i, n in enumerate(names) if n != lost], stroke)
        assert margin < 0.003
    two = [i for i, n in enumerate(names) if n not in ("FRONT LEFT", "MID LEFT")]
    assert wave_order(centres, two, stroke)[1] < 0
