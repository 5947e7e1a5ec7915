"""``hexotica drive``'s keys stop at the edge of ``robot.limits`` instead of being refused; the
Robot's own ``drive`` still raises outside it."""

from __future__ import annotations

import asyncio
import io

import pytest
from rich.console import Console

import hexotica
from hexotica.cli import drive as drive_cli
from hexotica.cli.drive import parse_script
from hexotica.cli.drive_panel import Screen
from hexotica.control.description import load
from hexotica.control.steer import Steering
from hexotica.node.robot import Robot
from hexotica.node.teleop import STEP_V, STEP_W
from hexotica.runtime import run_virtual


def _drive_real(script: str) -> tuple[Robot, list[str]]:
    async def go() -> tuple[Robot, list[str]]:
        async with hexotica.simulated_robot(seed=0) as robot:
            with Screen(Console(file=io.StringIO(), force_terminal=False), "test") as screen:
                async with asyncio.timeout(60):  # virtual seconds
                    await drive_cli.drive(robot, screen, script=parse_script(script),
                                          seconds=None)
            return robot, list(screen.notes)

    return run_virtual(go())


def test_a_key_past_the_fastest_vx_drives_at_the_limit_and_says_so() -> None:
    robot, notes = _drive_real(",".join(["up"] * 8) + ",wait 0.5,q")
    lim = robot.limits
    assert 7 * STEP_V < lim.vx < 8 * STEP_V  # the eighth key would pass it
    assert robot.command.vx == pytest.approx(lim.vx, abs=1e-6)
    assert robot.command.vx <= lim.vx
    assert (robot.command.vy, robot.command.wz) == (0.0, 0.0)
    assert "at the limit: vx = 0.08 m/s is outside Robot.limits.vx" in notes[-1]
    assert f"drive vx +{lim.vx:.3f} m/s" in notes[-1]
    assert not any("refused" in n for n in notes)


def test_a_key_past_the_foot_speed_rule_keeps_the_turn_and_stops_the_step() -> None:
    robot, notes = _drive_real("a,a,a," + ",".join(["up"] * 8) + ",wait 0.5,q")
    lim = robot.limits
    c = robot.command
    assert c.wz == pytest.approx(3 * STEP_W)  # the turn as the keys gave it
    assert 0.0 < c.vx < lim.vx
    # forward up to the edge: the fastest foot at the combined rule's limit
    assert robot.steering.fastest((c.vx, c.vy, c.wz)) == pytest.approx(lim.foot_speed, rel=1e-4)
    assert "Robot.limits.foot_speed" in notes[-1]


def test_drive_from_code_still_raises_outside_the_envelope() -> None:
    async def body(robot: Robot) -> None:
        with pytest.raises(ValueError, match=r"Robot\.limits\.vx"):
            await robot.drive(1.1 * robot.limits.vx, 0.0, 0.0)

    async def main() -> None:
        async with hexotica.simulated_robot(seed=0) as robot:
            await body(robot)

    run_virtual(main())


def test_clamp_from_a_command_outside_starts_from_standing_still() -> None:
    desc = load()
    s = Steering(desc, [leg for spec in desc.slaves for leg in spec.legs], rate=50.0)
    lim = s.limits("wave")  # a tripod command is outside the wave's envelope
    old = (0.05, 0.0, 0.0)
    got, why = s.clamp(lim, old, (0.06, 0.0, 0.0))
    assert why is not None
    assert "Robot.limits.vx" in why
    assert got[0] == pytest.approx(lim.vx, abs=1e-6)
    assert got[1:] == (0.0, 0.0)
    inside = (0.5 * lim.vx, 0.0, 0.0)
    assert s.clamp(lim, old, inside) == (inside, None)
