"""The public Robot calls refuse what they cannot use at once: TypeError for what is not a number
(a string, a bool, None), ValueError for what is not finite; on virtual time, bounded."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from typing import Any

import numpy as np
import pytest

from hexotica.node import arguments
from hexotica.node.robot import Robot
from hexotica.node.simulated import simulated_robot
from hexotica.runtime import run_virtual

NAN, INF = math.nan, math.inf

Call = Callable[[Robot], Awaitable[object]]

BAD: list[tuple[str, Call, type[Exception]]] = [
    ("wait nan", lambda r: r.wait(seconds=NAN), ValueError),
    ("wait inf", lambda r: r.wait(seconds=INF), ValueError),
    ("wait -1", lambda r: r.wait(seconds=-1.0), ValueError),
    ("wait '1'", lambda r: r.wait(seconds="1"), TypeError),  # type: ignore[arg-type]
    ("wait steps 1.5", lambda r: r.wait(steps=1.5), TypeError),  # type: ignore[arg-type]
    ("wait steps True", lambda r: r.wait(steps=True), TypeError),
    ("wait steps -1", lambda r: r.wait(steps=-1), ValueError),
    ("drive '0.03'", lambda r: r.drive("0.03", 0, 0), TypeError),  # type: ignore[arg-type]
    ("drive nan", lambda r: r.drive(NAN, 0, 0), ValueError),
    ("drive inf wz", lambda r: r.drive(0.02, 0, INF), ValueError),
    ("drive None", lambda r: r.drive(None, 0, 0), TypeError),  # type: ignore[arg-type]
    ("drive True", lambda r: r.drive(True, 0, 0), TypeError),
    ("walk speed nan", lambda r: r.walk("tripod", speed=NAN), ValueError),
    ("walk speed '50'", lambda r: r.walk("tripod", speed="50"), TypeError),  # type: ignore[arg-type]
    ("walk alpha inf", lambda r: r.walk("tripod", alpha=INF), ValueError),
    ("walk alpha '0'", lambda r: r.walk("tripod", alpha="0"), TypeError),  # type: ignore[arg-type]
    ("walk gait 1", lambda r: r.walk(1), TypeError),  # type: ignore[arg-type]
    ("change_gait None", lambda r: r.change_gait(None), TypeError),  # type: ignore[arg-type]
    ("disable_leg 3", lambda r: r.disable_leg(3), TypeError),  # type: ignore[arg-type]
]


@pytest.mark.parametrize(("what", "call", "error"), BAD, ids=[b[0] for b in BAD])
def test_a_bad_argument_raises_at_once_and_leaves_the_robot_as_it_was(
        what: str, call: Call, error: type[Exception]) -> None:
    async def t() -> None:
        async with simulated_robot(seed=1) as robot:
            await robot.drive(0.02, 0.0, 0.0)
            before = robot.command
            async with asyncio.timeout(1.0):  # virtual seconds: "at once" means no tick passes
                with pytest.raises(error):
                    await call(robot)
            assert robot.command == before
            assert robot.walking
            await robot.wait(steps=1)  # and it walks on

    run_virtual(t())


def test_numbers_of_every_real_kind_are_taken() -> None:
    async def t() -> None:
        async with simulated_robot(seed=1) as robot:
            await robot.drive(np.float64(0.02), 0, np.int64(0))  # type: ignore[arg-type]
            await robot.walk("tripod", speed=np.int32(40), alpha=0)  # type: ignore[arg-type]
            await robot.wait(seconds=np.float32(0.5))  # type: ignore[arg-type]
            await robot.wait(steps=np.int64(1), seconds=0)  # type: ignore[arg-type]
            assert robot.walking

    run_virtual(t())


def test_the_message_names_the_call_and_the_argument() -> None:
    with pytest.raises(TypeError, match=r"drive: vx must be a number, got '0.03' \(str\)"):
        arguments.number("drive", "vx", "0.03")
    with pytest.raises(ValueError, match="wait: seconds must be a finite number, got nan"):
        arguments.number("wait", "seconds", NAN)
    args: Any = ("wait", "steps", -2)
    with pytest.raises(ValueError, match="wait: steps must not be negative, got -2"):
        arguments.count(*args)
