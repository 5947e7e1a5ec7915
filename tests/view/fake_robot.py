"""A stand-in for hexotica.Robot that the view can draw: a kinematic tripod, no bus.

Every 20 ms (on the loop's clock) it integrates its command into the pose and alternates the
two tripods every half second while walking; feet sit on the via-point centres, swept back
along the stance. It records every call the view makes.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import math
from collections.abc import AsyncIterator

from hexotica.control import description
from hexotica.control.body import Pose, Twist, hip, stance_centre
from hexotica.control.description import RobotDescription
from hexotica.control.posing import BodyPose
from hexotica.control.steer import Limits, Steering
from hexotica.node.telemetry import BusFigures, LegPhase, LegSnapshot, Snapshot
from hexotica.proto import ErrorRecord

TRIPOD_A = {"FRONT RIGHT", "MID LEFT", "REAR RIGHT"}


class FakeRobot:
    def __init__(self, desc: RobotDescription | None = None, *, rate: float = 50.0,
                 gaits: tuple[str, ...] = ("tripod", "ripple")) -> None:
        self.desc = desc or description.load()
        self.rate = rate
        self.gaits = gaits
        self.command = Twist()
        self.gait = "tripod"
        self.walking = False
        self.odometry = Pose()
        self.calls: list[tuple[str, tuple[object, ...]]] = []
        self.t = 0.0
        self._ids = [i for spec in self.desc.slaves for i in spec.legs]
        self._queues: list[asyncio.Queue[Snapshot | None]] = []
        self._task: asyncio.Task[None] | None = None

    @functools.cached_property
    def steering(self) -> Steering:
        """The description's (for its envelope: the fake itself follows any twist)."""
        return Steering(self.desc, self._ids, rate=self.rate)

    @property
    def limits(self) -> Limits:
        return self.steering.limits(self.gait)

    async def __aenter__(self) -> FakeRobot:
        self._task = asyncio.create_task(self._run())
        return self

    async def __aexit__(self, *exc: object) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        for q in self._queues:
            with contextlib.suppress(asyncio.QueueFull):
                q.put_nowait(None)

    async def drive(self, vx: float, vy: float, wz: float) -> None:
        self.calls.append(("drive", (vx, vy, wz)))
        self.command = Twist(vx, vy, wz)
        self.walking = True

    async def change_gait(self, name: str) -> None:
        self.calls.append(("change_gait", (name,)))
        if name not in self.gaits:
            raise ValueError(f"no gait {name!r}")
        self.gait = name

    async def stop(self) -> None:
        self.calls.append(("stop", ()))
        self.command = Twist()
        self.walking = False

    #: where pose_body put the body (None: never posed)
    body_pose: BodyPose | None = None

    async def pose_body(self, x: float = 0.0, y: float = 0.0, z: float = 0.0,
                        yaw: float = 0.0) -> None:
        self.calls.append(("pose_body", (x, y, z, yaw)))
        self.body_pose = BodyPose(x, y, z, yaw)

    async def telemetry(self) -> AsyncIterator[Snapshot]:
        q: asyncio.Queue[Snapshot | None] = asyncio.Queue(maxsize=8)
        self._queues.append(q)
        try:
            while (snap := await q.get()) is not None:
                yield snap
        finally:
            self._queues.remove(q)

    def snapshot(self) -> Snapshot:
        phase_a = int(self.t * 2) % 2 == 0
        s = (self.t * 2) % 1.0  # progress through the half-second phase
        legs, feet = [], []
        for k, ident in enumerate(self._ids):
            name = f"{ident.module.value} {ident.side.value}"
            stance = (name in TRIPOD_A) == phase_a or not self.walking
            cx, cy, cz = stance_centre(self.desc, ident)
            dx = (0.03 - 0.06 * s) if self.walking and stance else 0.0
            dz = 0.0 if stance else 0.03 * math.sin(math.pi * s)
            feet.append((cx + dx, cy, cz + dz))
            legs.append(LegSnapshot(
                name=name, slave=k // 2 + 1, leg=k % 2, via=0 if stance else 3,
                phase=LegPhase.STANCE if stance else LegPhase.SWING, in_position=True,
                alpha=0.0, speed=60, error=ErrorRecord.NONE))
        return Snapshot(
            t=self.t, gait=self.gait, walking=self.walking, command=self.command, speed=60.0,
            steps=int(self.t * 2) if self.walking else 0, cycles=int(self.t), pose=self.odometry,
            legs=tuple(legs), hips=tuple(hip(self.desc, i) for i in self._ids),
            feet_commanded=tuple(feet), bus=BusFigures(requests=int(self.t * 300)))

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        k = 0
        while True:
            k += 1
            await asyncio.sleep(max(0.0, t0 + k / self.rate - loop.time()))
            dt = 1.0 / self.rate
            self.t = k * dt
            p, c = self.odometry, self.command
            h = p.heading + c.wz * dt
            self.odometry = Pose(p.x + (c.vx * math.cos(h) - c.vy * math.sin(h)) * dt,
                                 p.y + (c.vx * math.sin(h) + c.vy * math.cos(h)) * dt,
                                 (h + math.pi) % (2 * math.pi) - math.pi)
            snap = self.snapshot()
            for q in self._queues:
                if q.full():
                    q.get_nowait()
                q.put_nowait(snap)

