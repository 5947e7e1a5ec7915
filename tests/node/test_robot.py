"""hexotica.Robot on virtual time: the embedding API, steering while walking, gait changes,
odometry against the simulated feet, and braking on every way out."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable

import pytest

import hexotica
from hexotica.node.robot import Robot, RobotFailed
from hexotica.node.telemetry import LegPhase, Snapshot
from hexotica.proto import ErrorCode, Severity, StopLeg
from hexotica.runtime import run_virtual


def on_robot(body: Callable[[Robot], Awaitable[None]], **kw: object) -> None:
    async def main() -> None:
        async with hexotica.simulated_robot(**kw) as robot:  # type: ignore[arg-type]
            await body(robot)

    run_virtual(main())


def close(a: float, b: float, tol: float) -> bool:
    return abs(a - b) <= tol


def test_the_embedding_example_of_the_issue_runs_and_odometry_follows_the_feet() -> None:
    async def main() -> tuple[hexotica.Pose, hexotica.Pose, int, str]:
        async with hexotica.simulated_robot(seed=7) as robot:
            await robot.walk("tripod")
            await robot.wait(steps=6)
            assert robot.steps >= 6
            await robot.drive(vx=0.0, vy=0.03, wz=0.0)
            await robot.change_gait("ripple")
            await robot.wait(seconds=10)
            gait = robot.gait
            await robot.stop()
            assert robot.sim is not None
            return robot.odometry, robot.sim.pose, robot.steps, gait

    odo, feet, steps, gait = run_virtual(main())
    assert gait == "ripple"
    assert steps > 6
    assert odo.x > 0.15
    assert feet.x > 0.15
    assert odo.y > 0.05
    assert feet.y > 0.05
    assert close(odo.x, feet.x, 0.05)
    assert close(odo.y, feet.y, 0.05)
    assert abs(math.degrees(odo.heading)) < 10
    assert abs(math.degrees(feet.heading)) < 10


@pytest.mark.parametrize(
    ("twist", "expect"),
    [
        ((0.04, 0.0, 0.0), "x"),  # forward
        ((0.0, 0.03, 0.0), "y"),  # sideways, left
        ((0.0, -0.03, 0.0), "-y"),  # sideways, right
        ((0.0, 0.0, 0.3), "turn"),  # in place, counter-clockwise
        ((0.0, 0.0, -0.3), "-turn"),
    ],
)
def test_drive_moves_the_body_as_commanded_in_rep_103(
        twist: tuple[float, float, float], expect: str) -> None:
    out: dict[str, hexotica.Pose] = {}

    async def body(robot: Robot) -> None:
        await robot.drive(*twist)
        await robot.wait(seconds=8)
        assert robot.sim is not None
        out["odo"], out["feet"] = robot.odometry, robot.sim.pose

    on_robot(body)
    for pose in out.values():
        if expect == "x":
            assert pose.x > 0.15
            assert abs(pose.y) < 0.02
        elif expect.endswith("y"):
            sign = -1 if expect.startswith("-") else 1
            assert sign * pose.y > 0.08
            assert abs(pose.x) < 0.03
        else:
            sign = -1 if expect.startswith("-") else 1
            assert sign * math.degrees(pose.heading) > 45  # about 0.3 rad/s for 8 s
            assert math.hypot(pose.x, pose.y) < 0.03  # in place
        assert abs(math.degrees(pose.heading - out["feet"].heading)) < 15
    assert close(out["odo"].x, out["feet"].x, 0.03)
    assert close(out["odo"].y, out["feet"].y, 0.03)


@pytest.mark.parametrize("sequence", [("tripod", "wave", "ripple"), ("ripple", "tripod"),
                                      ("wave", "tripod")])
def test_gaits_change_while_walking_without_stopping_and_the_body_never_tips(
        sequence: tuple[str, ...]) -> None:
    async def body(robot: Robot) -> None:
        await robot.walk(sequence[0])
        await robot.wait(steps=4)
        steps = robot.steps
        for name in sequence[1:]:
            await robot.change_gait(name)
            await robot.wait(steps=3, seconds=40)
            assert robot.gait == name
            assert robot.steps >= steps + 3
            steps = robot.steps
        assert robot.walking
        assert robot.sim is not None
        margins = [m for m in robot.sim.observation.margins if not math.isnan(m)]
        assert min(margins) > 0  # statically stable throughout, switches included
        # no leg was braked on the way: the only STOP_LEG is none yet
        assert robot.master_stats.broadcasts == 0
        assert robot.sim.pose.x > 0.1

    on_robot(body)


def test_stop_brings_every_foot_down_then_stops_every_leg_and_walking_resumes() -> None:
    async def body(robot: Robot) -> None:
        await robot.walk("ripple")
        await robot.wait(seconds=3)
        await robot.stop()
        assert not robot.walking
        assert robot.sim is not None
        truth = robot.sim.truth()
        assert all(truth.on_ground)
        assert not any(leg.moving for node in robot.sim.nodes for leg in node.legs)
        assert all(s.phase is LegPhase.STANCE for s in robot.legs)
        x = robot.odometry.x
        await robot.wait(seconds=1)
        assert robot.odometry.x == pytest.approx(x)  # standing still
        await robot.walk("tripod")
        await robot.wait(steps=3)
        assert robot.odometry.x > x + 0.05

    on_robot(body)


def test_leaving_on_an_exception_brakes_every_leg_and_quits_the_slaves() -> None:
    seen: dict[str, object] = {}

    async def main() -> None:
        async with hexotica.simulated_robot() as robot:
            seen["robot"] = robot
            await robot.walk("tripod")
            await robot.wait(seconds=1.5)
            raise KeyError("the application's own bug")

    with pytest.raises(KeyError):
        run_virtual(main())
    robot = seen["robot"]
    assert isinstance(robot, Robot)
    assert robot.sim is not None
    assert all(node.quit.is_set() for node in robot.sim.nodes)
    assert not any(leg.moving for node in robot.sim.nodes for leg in node.legs)
    assert robot.master_stats.broadcasts >= 3  # STOP, STOP, QUIT


def test_a_cancelled_host_task_still_brakes_the_robot() -> None:
    seen: dict[str, Robot] = {}

    async def app() -> None:
        async with hexotica.simulated_robot() as robot:
            seen["robot"] = robot
            await robot.walk("wave")
            await asyncio.sleep(3600)

    async def main() -> None:
        task = asyncio.create_task(app())
        await asyncio.sleep(2.0)
        assert any(leg.moving for node in seen["robot"].sim.nodes  # type: ignore[union-attr]
                   for leg in node.legs)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    run_virtual(main())
    sim = seen["robot"].sim
    assert sim is not None
    assert not any(leg.moving for node in sim.nodes for leg in node.legs)


def test_telemetry_yields_a_snapshot_per_tick_and_a_slow_reader_never_slows_the_robot() -> None:
    async def body(robot: Robot) -> None:
        got: list[Snapshot] = []

        async def read(slow: bool) -> None:
            async for snap in robot.telemetry():
                got.append(snap) if not slow else await asyncio.sleep(1.0)
                if not slow and len(got) == 100:
                    return

        slow = asyncio.create_task(read(True))
        await robot.walk("tripod")
        await read(False)
        slow.cancel()
        times = [s.t for s in got]
        assert times == sorted(times)
        assert times[-1] - times[0] == pytest.approx(99 / robot.rate, rel=0.05)
        last = got[-1]
        assert last.gait == "tripod"
        assert last.walking
        assert len(last.legs) == 6
        assert last.sim is not None
        assert len(last.sim.joints) == 18
        assert len(last.feet_commanded) == 6
        assert len(last.hips) == 6

    on_robot(body)


def test_the_transaction_feed_sees_every_request_with_its_reply() -> None:
    async def body(robot: Robot) -> None:
        seen = []

        async def read() -> None:
            async for tr in robot.transactions():
                seen.append(tr)

        reader = asyncio.create_task(read())
        await asyncio.sleep(0)
        before = robot.master_stats.replies
        await robot.walk("tripod")
        await robot.wait(steps=2)
        await asyncio.sleep(0)
        reader.cancel()
        # every answered request, in order (the one in flight has no reply yet)
        assert len(seen) == robot.master_stats.replies - before > 20
        assert all(tr.reply is not None and tr.rtt > 0 for tr in seen)
        # the master's own account, on the robot's clock: one copy each on a clean line
        assert all(tr.attempts == 1 and tr.wait >= 0 for tr in seen)
        assert 0 <= seen[0].t <= robot.now

    on_robot(body)


@pytest.mark.parametrize(("twist", "match"), [((0.3, 0.0, 0.0), "Robot.limits.vx"),
                                              ((math.nan, 0.0, 0.0), "finite")])
def test_drive_refuses_what_the_wire_cannot_carry(twist: tuple[float, float, float],
                                                   match: str) -> None:
    async def body(robot: Robot) -> None:
        with pytest.raises(ValueError, match=match):
            await robot.drive(*twist)
        assert not robot.walking

    on_robot(body)


def test_a_failed_robot_raises_from_wait_and_from_every_command() -> None:
    async def body(robot: Robot) -> None:
        await robot.walk("tripod")
        await robot.wait(seconds=1)
        assert robot.sim is not None
        # every leg: one lost leg, even a corner one, the shifting wave walks on without
        for node in robot.sim.nodes:
            for leg in node.legs:
                leg.errors.notify(ErrorCode.ANG_NO_CHG, 0, 1, Severity.FATAL)
        with pytest.raises(RobotFailed, match="FATAL"):
            await robot.wait(seconds=30)
        with pytest.raises(RobotFailed):
            await robot.drive(0.01, 0.0, 0.0)
        assert not any(leg.moving for node in robot.sim.nodes for leg in node.legs)

    on_robot(body)


def test_the_public_names_are_exported_from_hexotica_itself() -> None:
    assert hexotica.Robot is Robot
    assert hexotica.RobotFailed is RobotFailed
    assert callable(hexotica.simulated_robot)
    assert StopLeg(0xFF).leg == 0xFF


def test_a_leg_taken_out_is_lifted_and_the_robot_walks_on_five_legs_stably() -> None:
    async def body(robot: Robot) -> None:
        await robot.walk("tripod")
        await robot.wait(seconds=3)
        x = robot.sim.pose.x if robot.sim else 0.0
        await robot.disable_leg("MID LEFT")
        await robot.wait(seconds=15)
        assert robot.gait == "wave (5 legs, shifting)"
        assert [name for _, name, _ in robot.legs_lost] == ["MID LEFT"]
        assert robot.sim is not None
        assert robot.sim.pose.x > x + 0.1  # it walked on
        lifted = robot.legs[robot.names.index("MID LEFT")]
        assert lifted.phase is LegPhase.LIFTED
        assert not robot.sim.truth().on_ground[robot.names.index("MID LEFT")]
        margins = [m for m in robot.sim.observation.margins if not math.isnan(m)]
        assert min(margins) > 0
        with pytest.raises(ValueError, match="only the wave"):
            await robot.change_gait("tripod")

    on_robot(body)


def test_a_dead_motor_takes_its_leg_out_and_a_corner_leg_stops_the_robot_saying_why() -> None:
    async def body(robot: Robot) -> None:
        from hexotica.devices import JointFault

        assert robot.sim is not None
        await robot.walk("tripod")
        await robot.wait(seconds=2)
        robot.sim.joints[robot.names.index("MID RIGHT")][2].inject(JointFault.DEAD_MOTOR)
        await robot.wait(seconds=15)
        assert [name for _, name, _ in robot.legs_lost] == ["MID RIGHT"]
        robot.sim.joints[robot.names.index("FRONT RIGHT")][1].inject(JointFault.BLOCKED)
        with pytest.raises(RobotFailed, match="no statically stable gait is left without "
                                              "FRONT RIGHT, MID RIGHT"):
            await robot.wait(seconds=30)
        assert not any(leg.moving for node in robot.sim.nodes for leg in node.legs)

    on_robot(body)


def test_leaving_brakes_with_several_stops_in_bounded_time_whatever_the_margin() -> None:
    seen: dict[str, float] = {}

    async def main() -> None:
        loop = asyncio.get_running_loop()
        async with hexotica.simulated_robot(margin=60.0) as robot:  # a minute of "margin"
            await robot.walk("tripod")
            await robot.wait(seconds=1.0)
            assert robot.sim is not None
            await robot.sim.nodes[1].stream.close()  # slave 2 goes deaf mid-walk
            await asyncio.sleep(0.3)
            seen["left"] = loop.time()
        seen["closed"] = loop.time()
        seen["copies"] = robot.master_stats.emergency_copies
        seen["moving"] = sum(leg.moving for node in robot.sim.nodes for leg in node.legs)

    run_virtual(main())
    assert seen["copies"] >= 2
    assert seen["closed"] - seen["left"] < 5.0  # not the minute a reply could take
    assert seen["moving"] == 0


def test_a_snapshots_gait_lateness_is_the_tasks_p99_recomputed_every_lateness_every_ticks() -> None:
    from hexotica.node.reporting import LATENESS_EVERY

    async def body(robot: Robot) -> None:
        await robot.walk("tripod")
        stats = robot._task.stats
        computed = set()
        for _ in range(200):
            await asyncio.sleep(0.02)
            snap = robot.snapshot()
            cache = robot.reporter._late_cache
            assert cache is not None
            at, p99 = cache
            computed.add(at)
            if stats.ticks <= LATENESS_EVERY:
                assert at == stats.ticks  # every new tick while there are few
            assert 0 <= stats.ticks - at < LATENESS_EVERY
            if at == stats.ticks:
                assert snap.lateness_p99_ms == (None if math.isnan(p99) else round(p99 * 1e3, 4))
                assert p99 == stats.lateness_p99 or math.isnan(p99)
        assert stats.ticks > 3 * LATENESS_EVERY
        assert len(computed) <= LATENESS_EVERY + stats.ticks // LATENESS_EVERY + 1

    on_robot(body)
