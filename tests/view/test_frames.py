import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hexotica.control import description
from hexotica.control.body import Pose, stance_centre, to_body
from hexotica.control.stability import hull_indices as convex_hull
from hexotica.node.telemetry import JointSample, LegPhase, SimTruth
from hexotica.view.frames import Framer, History, leg_id
from tests.view.fake_robot import FakeRobot

DESC = description.load()


def test_hull_of_a_square_with_a_point_inside_and_one_on_an_edge() -> None:
    pts = [(0.0, 0.0), (1.0, 0.0), (0.5, 0.5), (1.0, 1.0), (0.0, 1.0), (0.5, 0.0)]
    assert convex_hull(pts) == [0, 1, 3, 4]
    assert convex_hull(pts[:2]) == [0, 1]


@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=3, max_size=6))
def test_every_point_is_inside_or_on_the_hull(pts: list[tuple[float, float]]) -> None:
    hull = [pts[i] for i in convex_hull(pts)]
    if len(hull) < 3:
        return
    for px, py in pts:
        for (ax, ay), (bx, by) in zip(hull, hull[1:] + hull[:1], strict=True):
            assert (bx - ax) * (py - ay) - (by - ay) * (px - ax) >= -1e-9


def test_the_side_view_reaches_the_commanded_foot_by_inverse_kinematics() -> None:
    snap = FakeRobot().snapshot()
    frame = Framer(DESC).frame(snap)
    g = DESC.leg.geometry
    for side in frame["side"]:
        (fx, fz), (kx, kz), (tx, tz) = side["femur"], side["knee"], side["foot"]
        # rounded to 10 um
        assert math.hypot(kx - fx, kz - fz) == pytest.approx(g.length_1, abs=2e-5)
        assert math.hypot(tx - kx, tz - kz) == pytest.approx(g.length_2, abs=2e-5)
        assert side["foot"] == pytest.approx(side["target"], abs=2e-5)


def test_a_simulation_draws_the_true_feet_and_measured_joints() -> None:
    snap = FakeRobot().snapshot()
    ids = [leg_id(leg.name) for leg in snap.legs]
    # the true feet: each a centimetre outward of its stance centre; only two on the ground
    feet = tuple(to_body(DESC, i, (0.11, 0.0, -0.08)) for i in ids)
    joints = tuple(JointSample(f"{leg.name} {j}", 0.0, q, 0.0, 128)
                   for leg in snap.legs for j, q in (("coxa", 0.0), ("femur", 0.3),
                                                      ("tibia", -1.2)))
    truth = SimTruth(pose=Pose(0.5, 0.0, 0.0), feet=feet,
                     on_ground=(True, False, False, True, False, False), joints=joints,
                     stability_margin=-0.01)
    frame = Framer(DESC).frame(type(snap)(**{**{f: getattr(snap, f) for f in snap.__slots__},
                                             "sim": truth}))
    for got, want in zip(frame["feet"], feet, strict=True):
        assert got == pytest.approx(want, abs=1e-5)
    assert frame["ground"] == [True, False, False, True, False, False]
    assert sorted(frame["support"]) == [0, 3]
    knee = frame["side"][0]["knee"]
    assert knee[1] == pytest.approx(DESC.leg.geometry.length_1 * math.sin(0.3), abs=1e-5)
    assert frame["sim"]["stability_margin"] == -0.01
    assert stance_centre(DESC, ids[0]) != feet[0]


def test_history_keeps_the_phase_in_force_at_the_window_start_and_a_sparse_track() -> None:
    robot = FakeRobot()
    robot.walking = True
    history = History(window=2.0)
    for k in range(500):  # 10 s at 50 Hz, the body 1 mm further each tick
        robot.t = k * 0.02
        robot.odometry = Pose(x=0.001 * k)
        history.add(robot.snapshot())
    msg = history.message()
    start = 499 * 0.02 - 2.0
    assert msg["phases"][0][0] <= start < msg["phases"][1][0]
    assert all(p[1] != q[1] for p, q in zip(msg["phases"], msg["phases"][1:], strict=False))
    assert 150 <= len(msg["track"]) <= 170  # a point every 3 mm of 0.5 m
    assert {tuple(p) for p in msg["phases"][-1][1:]} != set()
    assert set(msg["phases"][-1][1]) <= {p.value for p in LegPhase}


def test_leg_names_parse_and_others_do_not() -> None:
    assert leg_id("MID LEFT").module.value == "MID"
    with pytest.raises(ValueError, match="not a leg"):
        leg_id("TAIL")


def test_a_posed_body_is_in_the_frame_and_none_otherwise() -> None:
    import dataclasses

    from hexotica.control.posing import BodyPose

    snap = FakeRobot().snapshot()
    assert Framer(DESC).frame(snap)["body_pose"] is None
    posed = dataclasses.replace(snap, body_pose=BodyPose(0.012, -0.004, 0.0, 0.05))
    assert Framer(DESC).frame(posed)["body_pose"] == {"x": 0.012, "y": -0.004, "z": 0.0,
                                                       "yaw": 0.05}
