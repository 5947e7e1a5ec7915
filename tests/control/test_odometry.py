import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hexotica.control.gait_log import GaitEvent
from hexotica.control.odometry import (
    Odometer,
    fit_twist,
    fit_twist_lstsq,
    integrate,
    measured_poses,
)

coord = st.floats(-0.3, 0.3, allow_nan=False)
speed = st.floats(-0.2, 0.2, allow_nan=False)


@given(st.lists(st.tuples(st.tuples(coord, coord), st.tuples(speed, speed)), min_size=2,
                max_size=6))
def test_the_closed_form_fit_is_the_least_squares_one(feet: list[tuple[tuple[float, float],
                                                                        tuple[float, float]]]
                                                       ) -> None:
    points, vel = [f[0] for f in feet], [f[1] for f in feet]
    spread = max(math.dist(p, q) for p in points for q in points)
    if spread < 1e-3:  # all feet in one place: the turn rate is not determined
        return
    assert fit_twist(points, vel) == pytest.approx(fit_twist_lstsq(points, vel), abs=1e-9)


def test_feet_of_a_rigid_twist_give_back_that_twist() -> None:
    vx, vy, wz = 0.03, -0.01, 0.4
    points = [(0.15, -0.16), (0.15, 0.16), (0.0, -0.16), (-0.15, 0.16)]
    vel = [(-(vx - wz * y), -(vy + wz * x)) for x, y in points]
    assert fit_twist(points, vel) == pytest.approx((vx, vy, wz))


def test_a_turn_integrates_along_the_arc() -> None:
    pose = (0.0, 0.0, 0.0, 0.0)
    for k in range(1, 1001):  # quarter circle of radius 1 in 1000 steps
        pose = integrate(pose, (math.pi / 2, 0.0, math.pi / 2), k / 1000)
    assert pose[1:] == pytest.approx((1.0, 1.0, math.pi / 2), abs=1e-6)


def test_the_odometer_counts_a_stroke_at_its_commanded_speed_until_it_is_done() -> None:
    odo = Odometer(0.06, [(0.15, -0.16), (0.15, 0.16)])
    for leg in (0, 1):
        odo.feed(GaitEvent(0.0, leg, "reached", 0))
        odo.feed(GaitEvent(0.0, leg, "move", 1, speed=50, alpha=0.0))
    assert odo.pose_at(0.6)[1] == pytest.approx(0.03)  # half a stroke at 50 mm/s
    assert odo.pose_at(5.0)[1] == pytest.approx(0.06)  # a stroke, then it stands
    odo.feed(GaitEvent(1.5, 0, "reached", 1))
    assert odo.pose_at(1.5)[1:] == pytest.approx((0.06, 0.0, 0.0))


def test_measured_poses_follow_feet_that_stay_on_the_ground() -> None:
    feet0 = [(0.15, -0.16, -0.08), (0.0, 0.16, -0.08), (-0.15, -0.16, -0.08)]
    feet1 = [(x - 0.01, y, z) for x, y, z in feet0]  # the feet went back: the body forward
    poses = measured_poses([0.0, 1.0], [feet0, feet1], ground_z=-0.07)
    assert poses[-1][1:] == pytest.approx((0.01, 0.0, 0.0))
