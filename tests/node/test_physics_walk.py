"""The same engine walks a MuJoCo hexapod (``physics="mujoco"``): what the physics confirms.

Every walk here is on virtual time and short (a few gait cycles); each is run once per module
and shared by the tests that read it.
"""

import math
from functools import cache

import pytest

from hexotica.bench.walk import walk_digest
from hexotica.control import description
from hexotica.control.body import to_body
from hexotica.control.description import LegId, Module, Side
from hexotica.control.kinematics import forward
from hexotica.control.mjcf import LEG_ORDER, nominal_height
from hexotica.control.simulated import neutral_posture
from hexotica.control.stability import stability_margin
from hexotica.devices import JointFault
from hexotica.node.batch_walk import JointFaultAt, RobotSim, WalkConfig, WalkResult
from hexotica.proto import Severity
from hexotica.runtime import run_virtual

pytest.importorskip("mujoco", reason="the physics extra (mujoco) is not installed")

#: simulated seconds per gait: three tripod phases, eight ripple or wave phases
SECONDS = {"tripod": 5.0, "ripple": 6.0, "wave": 6.0}
DESC = description.load()


@cache
def walk(gait: str, physics: str | None, seconds: float | None = None,
         fault: str | None = None) -> WalkResult:
    faults = () if fault is None else (JointFaultAt.parse(fault),)
    cfg = WalkConfig(gait=gait, seconds=seconds or SECONDS[gait], physics=physics,
                     joint_faults=faults)
    return run_virtual(RobotSim(DESC, cfg).run())


def _moved_after_start_up(result: WalkResult) -> float:
    """The physical body's x from the instant the master commanded the first stance stroke
    (the start-up before it pushes the body too, and the odometry does not count that)."""
    first = next(t for t, x, _, _ in result.poses if x != 0.0)
    at = max((p for p in result.observation.poses if p[0] <= first), key=lambda p: p[0])
    return result.plant_pose.x - at[1]


def test_the_same_seed_walks_the_same_physical_walk_bit_for_bit() -> None:
    cfg = WalkConfig(seconds=2.0, physics="mujoco", seed=3)
    one, two = (run_virtual(RobotSim(DESC, cfg).run()) for _ in range(2))
    assert walk_digest(one) == walk_digest(two)
    # repr: exact for floats, and NaN (no foot down yet) equal to NaN
    assert repr(one.observation.bodies) == repr(two.observation.bodies)
    assert one.summary()["physics"] == two.summary()["physics"]
    other = run_virtual(RobotSim(DESC, WalkConfig(seconds=2.0, physics="mujoco", seed=4)).run())
    assert repr(other.observation.bodies) != repr(one.observation.bodies)  # the seed counts


@pytest.mark.parametrize("gait", ["tripod", "ripple", "wave"])
def test_a_physical_walk_goes_as_far_as_the_kinematic_one_and_never_tips(gait: str) -> None:
    physical, kinematic = walk(gait, "mujoco"), walk(gait, None)
    assert physical.failure is None, physical.failure
    # a loaded joint may saturate its motor for a moment (MTR_SPD_LTD, a WARNING: the wave's
    # REAR RIGHT once, docs/walk.md); nothing that stops a leg
    assert [e for e in physical.observation.errors if e[2].severity > Severity.WARNING] == []
    assert physical.gait.steps >= kinematic.gait.steps - 1
    assert physical.plant_pose.x >= 0.8 * kinematic.plant_pose.x
    figures = physical.body_figures()
    assert figures is not None
    assert not figures["body_touched_floor"]
    assert float(figures["roll_max_deg"]) < 5.0  # type: ignore[arg-type]
    assert float(figures["pitch_max_deg"]) < 5.0  # type: ignore[arg-type]
    nominal = nominal_height(DESC)
    assert nominal - 0.01 <= float(figures["height_min_m"])  # type: ignore[arg-type]
    assert float(figures["height_max_m"]) <= nominal + 0.01  # type: ignore[arg-type]


@pytest.mark.parametrize("gait", ["tripod", "ripple", "wave"])
def test_the_odometry_is_within_a_fifth_of_the_physical_pose(gait: str) -> None:
    physical = walk(gait, "mujoco")
    moved = _moved_after_start_up(physical)
    assert moved > 0.05
    assert abs(physical.pose.x - moved) <= 0.2 * moved
    assert abs(physical.plant_pose.y) <= 0.2 * moved  # it walks straight


def test_the_snapshot_carries_the_physical_truth() -> None:
    import asyncio

    from hexotica.node.simulated import simulated_robot

    async def main() -> None:
        async with simulated_robot(physics="mujoco") as robot:
            await robot.walk("tripod")
            await asyncio.sleep(1.0)
            truth = robot.snapshot().sim
            assert truth is not None
            body = truth.body
            assert body is not None
            assert body.pose == truth.pose
            assert truth.on_ground == body.contacts  # what the recording and the page show
            assert abs(body.height - nominal_height(DESC)) < 0.01
            assert sum(body.contacts) >= 3
            down = [s for s, c in zip(body.slip, body.contacts, strict=True) if c]
            assert all(math.isfinite(s) and s >= 0 for s in down)
            assert all(math.isnan(s) for s, c in zip(body.slip, body.contacts, strict=True)
                       if not c)

    run_virtual(main())


def test_five_legs_stay_up_after_a_leg_is_lost() -> None:
    result = walk("tripod", "mujoco", 14.0, "MID LEFT:tibia:dead_motor@1")
    assert result.failure is None, result.failure
    assert [name for _, name, _ in result.legs_lost] == ["MID LEFT"]
    assert result.gait.name == "wave (5 legs, shifting)"  # the body shift (issue 16)
    lost_at = result.legs_lost[0][0]
    after = [b for b in result.observation.bodies if b[0] > lost_at]
    assert len(after) > 200  # several seconds on five legs
    assert all(not b[6] and abs(b[2]) < math.radians(5) and abs(b[3]) < math.radians(5)
               for b in after)
    assert result.plant_pose.x > 0.10


#: the healthy kinematic tripod's speed (m/s; docs/faults.md) and the share of it a walk on
#: five legs must keep (issue 16 item 3)
TRIPOD_SPEED, LOST_LEG_SHARE = 0.0461, 0.30
#: every single leg: the shifting wave walks on without any one (tests/node/test_shift.py)
WALKING_WITHOUT = ["FRONT LEFT", "FRONT RIGHT", "MID LEFT", "MID RIGHT", "REAR LEFT",
                   "REAR RIGHT"]


@pytest.mark.parametrize("leg", WALKING_WITHOUT)
def test_a_physical_body_walks_on_without_a_leg_in_the_shifting_wave(leg: str) -> None:
    # The tripod's phase times out at 12.6-14.4 s; 5 s to settle into the shifting wave, then
    # the body's travel over 20 s
    result = walk("tripod", "mujoco", 40.0, f"{leg}:tibia:dead_motor@8")
    assert result.failure is None, result.failure
    assert [name for _, name, _ in result.legs_lost] == [leg]
    assert result.gait.name == "wave (5 legs, shifting)"
    lost_at = result.legs_lost[0][0]
    start, end = lost_at + 5.0, lost_at + 25.0
    assert end <= result.observation.poses[-1][0]

    def pose(t: float) -> tuple[float, float, float, float]:
        return max((p for p in result.observation.poses if p[0] <= t), key=lambda p: p[0])

    (_, x0, y0, _), (_, x1, y1, h1) = pose(start), pose(end)
    # forward, at least 30% of the healthy tripod's speed; hardly sideways or turned (the feet
    # slip: without MID LEFT the body turned 8 degrees and went 6.5 cm left in 47.5 cm, the
    # most of the six; the kinematic simulation walks straight: docs/walk.md)
    assert x1 - x0 >= LOST_LEG_SHARE * TRIPOD_SPEED * (end - start)
    assert abs(y1 - y0) < 0.15 * (x1 - x0)
    assert abs(h1) < math.radians(10)
    # the body stays up from the loss on: never on the floor, within 1 cm of its nominal
    # height, roll and pitch under 3 degrees
    after = [b for b in result.observation.bodies if b[0] > lost_at]
    assert len(after) > 50 * 25
    nominal = nominal_height(DESC)
    for t, height, roll, pitch, _, _, on_floor in after:
        assert not on_floor, t
        assert nominal - 0.01 <= height <= nominal + 0.01, t
        assert abs(roll) < math.radians(3), t
        assert abs(pitch) < math.radians(3), t


def test_a_walk_that_tips_over_fails() -> None:
    import asyncio
    import contextlib
    from collections.abc import AsyncIterator

    from hexotica.node.robot import Robot

    @contextlib.asynccontextmanager
    async def kick(robot: Robot) -> AsyncIterator[None]:
        """A 5 N m roll torque on the body for 0.3 s, 2 s into the walk (no master can know)."""
        assert robot.sim is not None
        assert robot.sim.physics is not None
        world = robot.sim.physics.world
        base = world.model.body("base_link").id

        def push(torque: float) -> None:
            world.sync()
            world.data.xfrc_applied[base, 3] = torque

        loop = asyncio.get_running_loop()
        loop.call_later(2.0, push, 5.0)
        loop.call_later(2.3, push, 0.0)
        yield

    cfg = WalkConfig(seconds=3.0, physics="mujoco")
    result = run_virtual(RobotSim(DESC, cfg).run(around=kick))
    assert result.failure is not None
    assert result.failure.startswith("the body tipped over at 2.1")
    figures = result.body_figures()
    assert figures is not None
    assert float(figures["roll_max_deg"]) > 90  # type: ignore[arg-type]


def _stand_blocked(raised: set[LegId]) -> tuple[float, str | None]:
    """The robot at its stand keyframe with every joint jammed, the ``raised`` legs folded up
    off the floor: the kinematic margin of the feet left down, and what the physics says
    after 1.5 s (why it tipped, or None)."""
    from hexotica.node.physics import MujocoPlant

    class Clock:
        t = 0.0

        def __call__(self) -> float:
            return self.t

    clock = Clock()
    plant = MujocoPlant(DESC, clock)
    _, joints = plant(LEG_ORDER, 0)
    plant.start(LEG_ORDER)
    folded = (0.0, DESC.leg.joint_max[1], DESC.leg.joint_max[2])
    for ident, leg in zip(LEG_ORDER, joints, strict=True):
        for j, joint in enumerate(leg):
            joint.inject(JointFault.BLOCKED)
            if ident in raised:
                joint.set_angle(folded[j])
    foot = forward(DESC.leg.geometry, neutral_posture(DESC)).tolist()
    margin = stability_margin([to_body(DESC, i, foot)[:2] for i in LEG_ORDER
                               if i not in raised])
    clock.t = 1.5
    return margin, plant.tipped(plant.body())


def test_a_centre_of_mass_outside_the_support_really_tips() -> None:
    left = {i for i in LEG_ORDER if i.side is Side.LEFT}
    margin, tipped = _stand_blocked(left)
    assert margin < 0
    assert tipped is not None
    assert "touched the floor" in tipped
    # ... and a tripod's support, which the margin calls stable, holds it
    tripod = {i for i in LEG_ORDER if (i.side is Side.LEFT) == (i.module is Module.MID)}
    margin, tipped = _stand_blocked(tripod)
    assert margin > 0.03
    assert tipped is None
