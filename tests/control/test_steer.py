"""The steering's geometry (control/steer.py) without a robot: the ray to the stroke circle,
the landing that starts a chord, the envelope's rules."""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hexotica.control import body, description
from hexotica.control.gait import TOUCH_DOWN, GaitBase
from hexotica.control.gaits import make_gait
from hexotica.control.steer import Steering, ray_exit

DESC = description.load(None)
IDS = [leg for spec in DESC.slaves for leg in spec.legs]


def steering() -> Steering:
    return Steering(DESC, IDS, rate=50.0)


@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-math.pi, math.pi))
def test_the_ray_from_inside_the_circle_ends_on_it(qx: float, qy: float, a: float) -> None:
    r = 0.03
    q = (qx * r / math.sqrt(2), qy * r / math.sqrt(2))  # inside the circle
    u = (math.cos(a), math.sin(a))
    lam = ray_exit(q, u, r)
    assert lam >= 0
    assert math.hypot(q[0] + lam * u[0], q[1] + lam * u[1]) == pytest.approx(r, abs=1e-12)


def test_a_point_on_the_circle_moving_out_has_no_ray() -> None:
    assert ray_exit((0.03, 0.0), (1.0, 0.0), 0.03) == 0.0
    assert ray_exit((0.03, 0.0), (0.0, 1.0), 0.03) == pytest.approx(0.0, abs=1e-9)
    assert ray_exit((0.03, 0.0), (-1.0, 0.0), 0.03) == pytest.approx(0.06)


class _Leg:
    def __init__(self, ident: description.LegId) -> None:
        self.module, self.side = ident.module, ident.side


def _tripod() -> GaitBase:
    legs: list[Any] = [_Leg(i) for i in IDS]
    return make_gait("tripod", legs)


@pytest.mark.parametrize("heading", [0.0, 0.7, -2.0, math.pi])
def test_walking_straight_lands_where_the_seed_does(heading: float) -> None:
    s = steering()
    gait = _tripod()
    v = 0.05
    tw = (v * math.cos(heading), v * math.sin(heading), 0.0)
    for i in range(6):
        land = s.landing(gait, i, tw)
        assert land is not None
        assert body.wrap(land - heading) == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("twist", [(0.03, 0.0, 0.15), (0.0, 0.0, 0.2), (0.02, 0.01, -0.1)])
def test_a_landing_starts_a_chord_of_the_phase_along_the_body_point_velocity(
        twist: tuple[float, float, float]) -> None:
    s = steering()
    gait = _tripod()
    gait.set_speed(s.fastest(twist) * 1000.0)  # as the Robot does
    T = s.stance_time(gait)
    for i, ident in enumerate(IDS):
        land = s.landing(gait, i, twist)
        assert land is not None
        x, y, _ = body.via_point(DESC, ident, TOUCH_DOWN, land)
        aim = s._aim(i, (x, y), twist, T)
        assert aim is not None
        assert not math.isnan(aim[0])
        stroke = aim[1]
        stroke.t0, stroke.want = 0.0, T
        stroke.end_at(T)
        # the chord fits in the circle for the whole phase (within the wire's rounding of the
        # leg's and the gait's speeds to whole mm/s)
        assert stroke.lam >= stroke.speed * T - 0.002
        # and runs along the body point's velocity at its middle
        mid = stroke.at(T / 2)
        vx, vy = twist[0] - twist[2] * mid[1], twist[1] + twist[2] * mid[0]
        assert stroke.u[0] * -vx + stroke.u[1] * -vy == pytest.approx(math.hypot(vx, vy),
                                                                      rel=0.02)


def test_the_envelope_names_each_limit() -> None:
    s = steering()
    lim = s.limits("tripod")
    assert lim.foot_speed == pytest.approx(0.075)
    assert s.limits("wave").foot_speed < s.limits("ripple").foot_speed < lim.foot_speed
    with pytest.raises(ValueError, match=r"Robot\.limits\.vy"):
        s.check(lim, 0.0, -0.08, 0.0)
    with pytest.raises(ValueError, match=r"Robot\.limits\.pivot_clearance.*REAR RIGHT"):
        s.check(lim, -0.16 * 0.1, 0.15 * 0.1, 0.1)  # about (-0.15, -0.16): the rear right foot
    assert s.check(lim, 0.05, 0.0, 0.0) == pytest.approx(0.05)
