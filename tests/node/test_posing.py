"""Robot.pose_body: the standing body moves where asked over its feet (the simulated ground
truth, virtual time), refuses what the via points cannot reach, fits the mode machine, and a
walk after a pose starts as it should."""

from __future__ import annotations

import asyncio
import math
import re
from collections.abc import Awaitable, Callable
from pathlib import Path

import pytest

import hexotica
from hexotica.control import body
from hexotica.control.description import load
from hexotica.control.gait import LIFT_OFF, TOUCH_DOWN
from hexotica.control.posing import BodyPose, check_pose, feet_for, limits_for, pose_of
from hexotica.node.modes import Mode, PoseOverridden, RobotBusy, RobotFailed
from hexotica.node.robot import Robot
from hexotica.runtime import run_virtual

#: how far the true body may end from where it was asked (m, rad): the feet's segments are
#: timed open loop, STOP_LEG at the tick nearest their end (half a tick at 40 mm/s is 0.4 mm),
#: and the joints lag their reference a little
POS_TOL = 0.0015
YAW_TOL = 0.005
#: how far a true foot may stand from where the pose puts it (m, horizontally)
FOOT_TOL = 0.002

DESC = load()
IDS = [leg for spec in DESC.slaves for leg in spec.legs]
CENTRES = [body.stance_centre(DESC, i)[:2] for i in IDS]
NAMES = [f"{i.module.value} {i.side.value}" for i in IDS]


def on_robot(test: Callable[[Robot], Awaitable[None]]) -> None:
    async def main() -> None:
        async with hexotica.simulated_robot() as robot:
            await test(robot)

    run_virtual(main())


async def timed(call: Awaitable[object]) -> float:
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    await call
    return loop.time() - t0


def relative(a: hexotica.Pose, b: hexotica.Pose) -> tuple[float, float, float]:
    """Pose ``b`` in the frame of pose ``a`` (x, y, heading)."""
    c, s = math.cos(a.heading), math.sin(a.heading)
    dx, dy = b.x - a.x, b.y - a.y
    return (c * dx + s * dy, -s * dx + c * dy, body.wrap(b.heading - a.heading))


def all_down(robot: Robot) -> bool:
    assert robot.sim is not None
    truth = robot.sim.truth()
    return all(truth.on_ground) and all(
        t.reached and t.via in (TOUCH_DOWN, LIFT_OFF) for t in robot.gait_object.tracks)


# -- the geometry ----------------------------------------------------------------------------

def test_feet_for_and_pose_of_are_inverse() -> None:
    for pose in [(0.0, 0.0, 0.0), (0.02, -0.01, 0.0), (-0.005, 0.012, -0.08)]:
        got = pose_of(CENTRES, feet_for(CENTRES, *pose))
        assert got == pytest.approx(pose, abs=1e-12)


def test_a_body_moved_forward_puts_its_feet_behind_their_centres() -> None:
    feet = feet_for(CENTRES, 0.01, 0.0, 0.0)
    assert all(f == pytest.approx((c[0] - 0.01, c[1])) for f, c in zip(feet, CENTRES,
                                                                        strict=True))
    turned = feet_for(CENTRES, 0.0, 0.0, 0.05)  # a turn left: the feet turn right about it
    front_left = NAMES.index("FRONT LEFT")
    assert turned[front_left][0] > CENTRES[front_left][0]  # ahead-left foot swings forward


def test_the_envelope_is_the_stroke_circle_less_the_in_position_tolerance() -> None:
    lim = limits_for(CENTRES, 0.03, DESC.leg.in_position_tolerance)
    assert lim.x == lim.y == lim.reach == pytest.approx(0.025)
    corner = math.hypot(0.15, 0.16)
    assert lim.yaw == pytest.approx(2 * math.asin(0.025 / (2 * corner)))
    assert (lim.z, lim.roll, lim.pitch) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(("kwargs", "words"), [
    ({"x": 0.05}, "x 0.05 m is outside the body's reach (-0.025..0.025 m"),
    ({"y": -0.03}, "y -0.03 m is outside the body's reach (-0.025..0.025 m"),
    ({"yaw": 0.2}, "yaw 0.2 rad is outside the body's reach (-0.114..0.114 rad"),
    ({"x": 0.02, "y": 0.02}, "foot 28.3 mm from its stroke centre, outside the body's "
                                 "reach (Robot.pose_limits.reach = 25 mm)"),
    ({"z": 0.01}, "z 0.01 m is refused: the body cannot be raised"),
    ({"z": -0.01}, "z -0.01 m is refused: the body cannot be lowered"),
    ({"roll": 0.05}, "roll 0.05 rad is refused"),
    ({"pitch": -0.05}, "pitch -0.05 rad is refused"),
    ({"x": math.nan}, "x must be a finite number"),
])
def test_a_pose_outside_the_workspace_raises_naming_the_bound(kwargs: dict[str, float],
                                                              words: str) -> None:
    lim = limits_for(CENTRES, 0.03, DESC.leg.in_position_tolerance)
    args = {"x": 0.0, "y": 0.0, "z": 0.0, "yaw": 0.0} | kwargs
    with pytest.raises(ValueError, match=re.escape(words)):
        check_pose(lim, NAMES, CENTRES, **args)


# -- on the simulated robot ------------------------------------------------------------------

POSES = [BodyPose(0.02, 0.0, 0.0, 0.0), BodyPose(0.0, -0.02, 0.0, 0.0),
         BodyPose(-0.008, 0.006, 0.0, 0.05), BodyPose(0.0, 0.0, 0.0, -0.1),
         BodyPose(0.0, 0.0, 0.0, 0.0)]


def test_the_body_moves_where_asked_every_foot_on_the_ground() -> None:
    async def test(robot: Robot) -> None:
        assert robot.sim is not None
        assert robot.snapshot().body_pose is None  # never posed
        took = await timed(robot.pose_body())  # from the feet hanging at the start
        assert took <= robot.pose_bound
        assert robot.mode is Mode.STANDING
        assert all_down(robot)
        assert robot.body_pose == BodyPose()
        origin = robot.sim.pose
        errors = len(robot.sim.observation.errors)
        for pose in POSES:
            took = await timed(robot.pose_body(pose.x, pose.y, 0.0, pose.yaw))
            assert took <= robot.pose_bound
            assert robot.mode is Mode.STANDING
            assert all_down(robot)
            x, y, yaw = relative(origin, robot.sim.pose)
            assert (x, y) == pytest.approx((pose.x, pose.y), abs=POS_TOL), pose
            assert yaw == pytest.approx(pose.yaw, abs=YAW_TOL), pose
            want = feet_for(CENTRES, pose.x, pose.y, pose.yaw)
            for (fx, fy, _), (wx, wy) in zip(robot.sim.truth().feet, want, strict=True):
                assert math.hypot(fx - wx, fy - wy) <= FOOT_TOL, pose
            assert robot.body_pose is not None
            assert robot.snapshot().body_pose == robot.body_pose
            assert (robot.body_pose.x, robot.body_pose.y, robot.body_pose.yaw) == \
                pytest.approx((pose.x, pose.y, pose.yaw), abs=1e-9)
        assert len(robot.sim.observation.errors) == errors  # nothing latched

    on_robot(test)


def test_pose_body_outside_the_limits_raises_and_moves_nothing() -> None:
    async def test(robot: Robot) -> None:
        with pytest.raises(ValueError, match=r"x 0.05 m is outside the body's reach"):
            await robot.pose_body(x=0.05)
        with pytest.raises(ValueError, match="cannot be lowered"):
            await robot.pose_body(z=-0.01)
        with pytest.raises(TypeError):
            await robot.pose_body(x="1")  # type: ignore[arg-type]
        assert robot.mode is Mode.STANDING
        assert robot.gait_object.log.events == []  # nothing was sent

    on_robot(test)


def test_a_pose_is_refused_while_walking_and_a_walk_while_posing() -> None:
    async def test(robot: Robot) -> None:
        await robot.walk("tripod")
        await robot.wait(seconds=1.0)
        with pytest.raises(RobotBusy, match="pose_body refused: the robot is walking"):
            await robot.pose_body(x=0.01)
        await robot.stop()
        posing = asyncio.ensure_future(robot.pose_body(x=0.01))
        await robot.wait(seconds=0.1)
        assert robot.mode is Mode.POSING
        assert not robot.walking
        with pytest.raises(RobotBusy, match="walk refused: the body is being posed"):
            await robot.walk("tripod")
        with pytest.raises(RobotBusy, match="walk refused"):
            await robot.drive(0.02, 0.0, 0.0)
        with pytest.raises(RobotBusy, match="disable_leg refused"):
            await robot.disable_leg("MID LEFT")
        await robot.change_gait("ripple")  # for the next walk
        assert robot.mode is Mode.POSING
        await posing
        assert robot.snapshot().walking is False
        assert robot.driver.mode is Mode.STANDING
        assert robot.selected_gait == "ripple"

    on_robot(test)


def test_a_stop_while_posing_ends_the_pose_where_the_feet_are() -> None:
    async def test(robot: Robot) -> None:
        assert robot.sim is not None
        await robot.pose_body()
        origin = robot.sim.pose
        posing = asyncio.ensure_future(robot.pose_body(x=0.02))
        await robot.wait(seconds=0.3)  # about half way (40 mm/s)
        took = await timed(robot.stop())
        assert took <= 0.1
        with pytest.raises(PoseOverridden, match="stop"):
            await posing
        assert robot.mode is Mode.STANDING
        assert all_down(robot)
        x, _, _ = relative(origin, robot.sim.pose)
        assert 0.004 < x < 0.016
        assert robot.body_pose is not None
        assert robot.body_pose.x == pytest.approx(x, abs=POS_TOL)

    on_robot(test)


def test_a_second_pose_re_aims_the_first() -> None:
    async def test(robot: Robot) -> None:
        assert robot.sim is not None
        await robot.pose_body()
        origin = robot.sim.pose
        first = asyncio.ensure_future(robot.pose_body(x=0.02))
        await robot.wait(seconds=0.2)
        await robot.pose_body(y=0.015)
        with pytest.raises(PoseOverridden, match="re-aimed"):
            await first
        x, y, yaw = relative(origin, robot.sim.pose)
        assert (x, y) == pytest.approx((0.0, 0.015), abs=POS_TOL)
        assert yaw == pytest.approx(0.0, abs=YAW_TOL)
        assert all_down(robot)

    on_robot(test)


def test_a_failed_robot_refuses_a_pose() -> None:
    async def test(robot: Robot) -> None:
        robot.fail("pulled the plug")
        await asyncio.sleep(0.1)
        with pytest.raises(RobotFailed):
            await robot.pose_body(x=0.01)

    on_robot(test)


def test_no_pose_with_a_leg_out_of_service() -> None:
    async def test(robot: Robot) -> None:
        await robot.disable_leg("MID LEFT")
        await robot.stop()
        with pytest.raises(ValueError, match="MID LEFT out of service"):
            await robot.pose_body(x=0.01)

    on_robot(test)


def walk_distance(robot: Robot, start: hexotica.Pose) -> float:
    assert robot.sim is not None
    return relative(start, robot.sim.pose)[0]


def test_a_walk_after_a_pose_starts_as_a_walk_from_the_start() -> None:
    """The feet are re-adopted (through the air, a leg at a time, as after a gait change); from
    then on the walk goes straight ahead as fast as the first walk from the start does, the
    odometry (the gait's model of the feet) follows the true body, nothing latched."""
    got: dict[str, float] = {}

    async def steady(robot: Robot, key: str) -> None:
        assert robot.sim is not None
        await robot.wait(seconds=4.0)  # the start-up (and the re-adoption) done
        start, odo = robot.sim.pose, robot.odometry
        await robot.wait(seconds=4.0)
        got[key] = relative(start, robot.sim.pose)[0]
        got[key + " odometry"] = relative(odo, robot.odometry)[0]
        got[key + " sideways"] = relative(start, robot.sim.pose)[1]
        got[key + " turn"] = relative(start, robot.sim.pose)[2]
        assert robot.failure is None

    async def posed(robot: Robot) -> None:
        assert robot.sim is not None
        await robot.walk("tripod")
        await robot.wait(seconds=2.0)
        await robot.stop()
        await robot.pose_body(x=-0.008, y=0.006, yaw=0.05)
        await robot.walk("tripod")
        assert robot.body_pose is None
        await steady(robot, "posed")
        await robot.stop()
        assert all_down(robot)
        assert robot.sim.observation.errors == []

    async def plain(robot: Robot) -> None:
        await robot.walk("tripod")
        await steady(robot, "plain")

    on_robot(posed)
    on_robot(plain)
    assert got["plain"] > 0.15  # 4 s at 50 mm/s
    assert got["posed"] == pytest.approx(got["plain"], rel=0.05)
    assert got["posed odometry"] == pytest.approx(got["posed"], rel=0.1)
    assert abs(got["posed sideways"]) < 0.005
    assert abs(got["posed turn"]) < 0.02


def test_a_leg_stopped_by_an_error_mid_move_fails_the_robot_within_the_bound() -> None:
    async def test(robot: Robot) -> None:
        from hexotica.devices import JointFault

        assert robot.sim is not None
        await robot.pose_body()
        robot.sim.joints[robot.names.index("MID RIGHT")][0].inject(JointFault.BLOCKED)
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        with pytest.raises(RobotFailed, match="posing: MID RIGHT latched STOP: ERR_ANG_NO_CHG"):
            await robot.pose_body(x=0.02)  # the coxa is what moves a mid foot forward
        assert loop.time() - t0 <= robot.pose_bound
        assert robot.mode is Mode.FAILED
        assert not any(leg.moving for node in robot.sim.nodes for leg in node.legs)

    on_robot(test)


def test_the_recording_has_the_posed_body_for_outside_tools(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from hexotica.record import Recorder, read_recording

    path = tmp_path / "posed.mcap"

    async def main() -> None:
        async with hexotica.simulated_robot() as robot, Recorder(robot, path):
            await robot.pose_body(x=0.01, y=-0.005, yaw=0.04)
            await robot.wait(seconds=0.2)

    run_virtual(main())
    posed = []
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _m, decoded in reader.iter_decoded_messages(log_time_order=True):
            if channel.topic == "/hexotica/pose/body":
                assert schema is not None
                assert schema.name == "geometry_msgs/msg/PoseStamped"
                assert decoded.header.frame_id == "base_link"
                posed.append(decoded.pose)
    assert posed  # while the pose holds: during the move, and standing after it
    last = posed[-1]
    assert (last.position.x, last.position.y, last.position.z) == pytest.approx(
        (0.01, -0.005, 0.0), abs=1e-9)
    assert 2 * math.atan2(last.orientation.z, last.orientation.w) == pytest.approx(0.04)
    back = read_recording(path)
    held = [s.body_pose for s in back.snapshots if s.body_pose is not None]
    assert len(held) == len(posed)
    assert (held[-1].x, held[-1].y, held[-1].yaw) == pytest.approx((0.01, -0.005, 0.04),
                                                                     abs=1e-9)
    assert back.snapshots[0].body_pose is None  # before the feet were adopted


def test_a_leg_lost_after_a_pose_the_shifting_wave_steps_the_posed_feet_through_the_air() -> None:
    """The shifting wave starts from every foot at its lift-off point; from a posed stance the
    feet step there (a ground push from where a pose left them would slip the body)."""
    async def test(robot: Robot) -> None:
        assert robot.sim is not None
        await robot.pose_body(x=0.015, y=-0.01, yaw=0.03)
        await robot.disable_leg("MID LEFT")
        await robot.stop()
        start = robot.sim.pose
        await robot.walk("wave")
        await robot.wait(seconds=1.0)  # the five feet stepped, nothing shifted yet
        x, y, yaw = relative(start, robot.sim.pose)
        assert math.hypot(x, y) < 0.002
        assert abs(yaw) < 0.003
        await robot.wait(seconds=9.0)
        assert robot.failure is None
        assert relative(start, robot.sim.pose)[0] > 0.08

    on_robot(test)
