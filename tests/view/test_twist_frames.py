"""The frame's twist: the command beside the body's measured twist (odometry, and the truth in
a simulation), and the history's window of them for the plot (issue 16 item 4)."""

import dataclasses
import math

import pytest

from hexotica.control import description
from hexotica.control.body import Pose, Twist
from hexotica.node.telemetry import JointSample, SimTruth, Snapshot
from hexotica.view.frames import Framer, History
from tests.view.fake_robot import FakeRobot

DESC = description.load()


def _arc(twist: Twist, t: float) -> Pose:
    """The pose after ``t`` s at a constant body ``twist`` from the origin (exact)."""
    h = twist.wz * t
    if twist.wz == 0:
        return Pose(twist.vx * t, twist.vy * t, 0.0)
    sx, cx = math.sin(h) / twist.wz, (1 - math.cos(h)) / twist.wz
    return Pose(twist.vx * sx - twist.vy * cx, twist.vx * cx + twist.vy * sx, h)


def test_a_frame_shows_the_commanded_twist_beside_the_measured_and_the_true_one() -> None:
    robot = FakeRobot()
    robot.walking = True
    robot.command = Twist(0.05, 0.0, 0.2)
    odometry, truth = Twist(0.04, -0.01, 0.25), Twist(0.03, 0.005, 0.18)
    snap = robot.snapshot()
    base = FakeSim(snap)
    history = History()
    framer = Framer(DESC)
    frames = []
    for k in range(100):  # 2 s at 50 Hz
        t = k * 0.02
        s = base.at(t, _arc(odometry, t), _arc(truth, t))
        history.add(s)
        frames.append(framer.frame(s, history.twists))
    # not measured until half a window of poses
    assert frames[0]["twist"]["measured"] is None
    assert frames[0]["twist"]["truth"] is None
    last = frames[-1]["twist"]
    assert last["window"] == history.twists.window == 0.5
    assert last["command"] == {"vx": 0.05, "vy": 0.0, "wz": 0.2} == frames[-1]["command"]
    # a chord of the arc over 0.5 s: short of the arc by at most (wz * 0.25)^2 / 6
    for got, want in ((last["measured"], odometry), (last["truth"], truth)):
        assert got["vx"] == pytest.approx(want.vx, rel=2e-3)
        assert got["vy"] == pytest.approx(want.vy, rel=2e-3, abs=1e-5)
        assert got["wz"] == pytest.approx(want.wz, abs=1e-5)
    # without the measurement (or without a simulation) the frame says so
    alone = Framer(DESC).frame(robot.snapshot())["twist"]
    assert (alone["measured"], alone["truth"], alone["window"]) == (None, None, None)
    plain = History()
    for k in range(50):
        robot.t, robot.odometry = k * 0.02, _arc(odometry, k * 0.02)
        plain.add(robot.snapshot())
    assert plain.twists.measured is not None
    assert plain.twists.measured.wz == pytest.approx(odometry.wz, abs=1e-6)
    assert Framer(DESC).frame(robot.snapshot(), plain.twists)["twist"]["truth"] is None
    # the history sends the last window of them, for the plot over time
    logged = history.message()["twists"]
    assert len(logged) == 100  # 2 s of a 12 s window
    assert logged[0] == [0.0, [0.05, 0.0, 0.2], None, None]
    assert logged[-1] == [frames[-1]["t"], [0.05, 0.0, 0.2],
                          [last["measured"][k] for k in ("vx", "vy", "wz")],
                          [last["truth"][k] for k in ("vx", "vy", "wz")]]
    short = History(window=1.0)
    for k in range(100):
        short.add(base.at(k * 0.02, _arc(odometry, k * 0.02), _arc(truth, k * 0.02)))
    assert [e[0] for e in short.message()["twists"]] == [k * 0.02 for k in range(49, 100)]
    # a replay that jumps forgets what it measured
    history.clear()
    assert (history.twists.measured, history.twists.truth) == (None, None)
    assert history.message()["twists"] == []


class FakeSim:
    """Snapshots of one robot at other times and poses, with a simulation's truth."""

    def __init__(self, snap: Snapshot) -> None:
        self.snap = snap
        self.fields = {f: getattr(snap, f) for f in snap.__slots__}
        joints = tuple(JointSample(f"{leg.name} {j}", 0.0, 0.0, 0.0, 128)
                       for leg in snap.legs for j in ("coxa", "femur", "tibia"))
        self.sim = SimTruth(pose=Pose(), feet=snap.feet_commanded,
                            on_ground=(True,) * 6, joints=joints, stability_margin=0.05)

    def at(self, t: float, odometry: Pose, truth: Pose) -> Snapshot:
        sim = dataclasses.replace(self.sim, pose=truth)
        return Snapshot(**{**self.fields, "t": t, "pose": odometry, "sim": sim})
