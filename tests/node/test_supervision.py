"""A raising control step, end to end: it is never reported healthy, whoever is asking."""

import pytest

import hexotica
from hexotica.control.leg_info import LegErrorLatched
from hexotica.node.robot import RobotFailed
from hexotica.proto import ErrorCode, Severity
from hexotica.runtime import run_virtual


@pytest.mark.pure_only
def test_a_slave_whose_control_loop_dies_fails_the_walking_robot_naming_slave_and_leg() -> None:
    async def main() -> None:
        async with hexotica.simulated_robot(seed=3) as robot:
            await robot.walk("tripod")
            await robot.wait(steps=2)
            sim = robot.sim
            assert sim is not None
            # slave 1: the front legs (a pair whose loss stops the robot; slave 2's two mid legs
            # lost, the corners walk on: tests/node/test_shift_pairs.py)
            node = next(n for n in sim.nodes if n.address == 1)

            def boom() -> None:
                raise RuntimeError("a broken controller")

            node.legs[1].trajectory_tick = boom  # type: ignore[method-assign]
            with pytest.raises(RobotFailed) as info:
                await robot.wait(seconds=10.0)
            cause = info.value.__cause__
            assert isinstance(cause, LegErrorLatched)
            assert cause.slave == 1
            assert cause.severity == Severity.FATAL
            assert cause.error.num == ErrorCode.CTL_LOOP_FAILED
            assert "ERR_CTL_LOOP_FAILED" in str(info.value)
            assert node.failure is not None
            # the other slaves' loops are alive; slave 1's legs are braked
            assert all(n.failure is None for n in sim.nodes if n is not node)
            assert not any(leg.moving for leg in node.legs)

    run_virtual(main())
