"""A stand-in for hexotica.Robot with the methods ``hexotica drive`` uses: it records the calls
and moves its pose by the commanded twist on the loop's clock, so a test sees the panel change."""

from __future__ import annotations

import asyncio
import functools
import math
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from hexotica.control.body import Pose, Twist
from hexotica.control.description import load
from hexotica.control.posing import BodyPose
from hexotica.control.steer import Limits, Steering
from hexotica.node.telemetry import BusFigures, LegPhase, LegSnapshot, Snapshot
from hexotica.proto import ErrorRecord

LEGS = ("FRONT RIGHT", "MID RIGHT", "REAR RIGHT", "FRONT LEFT", "MID LEFT", "REAR LEFT")


class FakeRobot:
    def __init__(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._t0 = self._loop.time()
        self._t = 0.0
        self.calls: list[tuple[object, ...]] = []
        self.gait = "tripod"
        self.command = Twist()
        self.walking = False
        self.pose = Pose()
        self.body_pose: BodyPose | None = None
        self.closed = False
        self.fail_on: str | None = None

    @property
    def now(self) -> float:
        return self._loop.time() - self._t0

    @functools.cached_property
    def steering(self) -> Steering:
        """The packaged robot's (for its envelope: the fake itself follows any twist)."""
        desc = load()
        return Steering(desc, [leg for spec in desc.slaves for leg in spec.legs], rate=50.0)

    @property
    def limits(self) -> Limits:
        return self.steering.limits(self.gait)

    def _advance(self) -> None:
        now = self.now
        dt, self._t = now - self._t, now
        if not self.walking:
            return
        c, h = self.command, self.pose.heading
        x = self.pose.x + dt * (c.vx * math.cos(h) - c.vy * math.sin(h))
        y = self.pose.y + dt * (c.vx * math.sin(h) + c.vy * math.cos(h))
        self.pose = Pose(x, y, math.remainder(h + dt * c.wz, math.tau))

    async def drive(self, vx: float, vy: float, wz: float) -> None:
        self._advance()
        self.calls.append(("drive", vx, vy, wz))
        if self.fail_on == "drive":
            from hexotica.errors import HexoticaError

            raise HexoticaError("FRONT RIGHT (slave 1 leg 0): FATAL error")
        self.command = Twist(vx, vy, wz)
        self.walking = True

    async def change_gait(self, name: str) -> None:
        self.calls.append(("gait", name))
        self.gait = name

    async def stop(self) -> None:
        self._advance()
        self.calls.append(("stop",))
        self.command = Twist()
        self.walking = False

    async def pose_body(self, x: float = 0.0, y: float = 0.0, z: float = 0.0,
                        yaw: float = 0.0) -> None:
        self.calls.append(("pose", x, y, z, yaw))
        if self.walking:
            from hexotica.node.modes import RobotBusy

            raise RobotBusy("pose_body refused: the robot is walking; stop() first")
        if abs(x) > 0.025:
            raise ValueError(f"x {x:g} m is outside the body's reach (-0.025..0.025 m)")
        self.body_pose = BodyPose(x, y, z, yaw)

    async def wait(self, *, seconds: float | None = None) -> None:
        await asyncio.sleep(seconds or 0.0)

    async def __aexit__(self, *exc_info: object) -> None:
        """Leaving the robot's context, as ``brake_first`` does before the view closes."""
        if not self.closed:
            self.calls.append(("braked",))
            self.walking = False

    def snapshot(self) -> Snapshot:
        self._advance()
        phase = LegPhase.STANCE if self.walking else LegPhase.IDLE
        legs = tuple(LegSnapshot(name, i // 3 + 1, i % 3, 2 if self.walking else None, phase,
                                 True, 0.0, 60, ErrorRecord.NONE) for i, name in enumerate(LEGS))
        return Snapshot(t=self.now, gait=self.gait, walking=self.walking, command=self.command,
                        speed=60.0, steps=int(self.now), cycles=int(self.now) // 2,
                        pose=self.pose, legs=legs, hips=(), feet_commanded=(),
                        bus=BusFigures(requests=10, replies=10), body_pose=self.body_pose)


@asynccontextmanager
async def fake_robot(made: list[FakeRobot] | None = None) -> AsyncIterator[FakeRobot]:
    robot = FakeRobot()
    if made is not None:
        made.append(robot)
    try:
        yield robot
    finally:
        robot.calls.append(("closed",))
        robot.closed = True
