"""An in-memory stand-in for the master's LegInfo proxies, for the gait tests (virtual time).

Each fake leg walks straight between the packaged robot's via points at the commanded speed
(plus a fixed settling time), and says it is in position once it has arrived; ``stuck`` makes
it never arrive. Every call is recorded with the loop time.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field

from hexotica.control.description import Module, Side
from hexotica.proto import ErrorRecord, SndStatus
from hexotica.runtime import run_virtual

VIAS = [(0.10, 0.03, -0.08), (0.10, -0.03, -0.08), (0.10, -0.03, -0.05), (0.10, 0.03, -0.05)]
NEUTRAL = (0.10, 0.0, -0.065)
SETTLE = 0.03  # s a real leg takes to settle within tolerance and be polled


@dataclass
class FakeLeg:
    bus: object
    slave: int
    leg: int
    side: Side
    module: Module
    stuck: bool = False
    via: int | None = None
    speed: int = 0
    pos: tuple[float, float, float] = NEUTRAL
    arrive_at: float = 0.0
    sent_at: float = 0.0
    alpha: float = 0.0  # the last direction of travel it was sent (radians)
    calls: list[tuple[float, str, int | None]] = field(default_factory=list)

    def _now(self) -> float:
        return asyncio.get_running_loop().time()

    async def move(self, via: int, speed: int) -> None:
        assert 0 <= via <= 3
        assert 1 <= speed <= 255
        now = self._now()
        self.calls.append((now, "move", via))
        self.pos = self.position()
        self.via, self.speed, self.sent_at = via, speed, now
        self.arrive_at = now + math.dist(self.pos, VIAS[via]) / (speed / 1000.0) + SETTLE

    async def dirn(self, alpha: float) -> None:
        self.calls.append((self._now(), "dirn", None))
        self.alpha = alpha

    async def start(self, speed: int) -> None:
        raise AssertionError("the gaits step with MOVE_LEG, never START_LEG")

    async def stop(self) -> None:
        self.calls.append((self._now(), "stop", None))
        self.pos = self.position()
        self.via = None

    async def status(self) -> SndStatus:
        return SndStatus(
            leg=self.leg, via=self.via or 0, in_pos=self.arrived(), moving=not self.arrived(),
            error=ErrorRecord.NONE,
        )

    async def resume(self) -> None:
        self.calls.append((self._now(), "resume", self.via))
        if self.via is not None:
            await self.move(self.via, self.speed)

    async def in_position(self) -> bool:
        self.calls.append((self._now(), "poll", self.via))
        return self.arrived()

    def arrived(self) -> bool:
        return self.via is not None and not self.stuck and self._now() >= self.arrive_at

    def position(self) -> tuple[float, float, float]:
        """Where the foot is now (straight line at constant speed since the last move)."""
        if self.via is None:
            return self.pos
        target = VIAS[self.via]
        d = math.dist(self.pos, target)
        travelled = (self._now() - self.sent_at) * self.speed / 1000.0
        if travelled >= d:
            return target
        k = travelled / d
        x, y, z = (a + k * (b - a) for a, b in zip(self.pos, target, strict=True))
        return (x, y, z)


def six_legs() -> list[FakeLeg]:
    """The packaged topology: slaves 1 FRONT, 2 MID, 3 REAR; leg 0 RIGHT, leg 1 LEFT."""
    return [
        FakeLeg(None, addr, i, side, module)
        for addr, module in ((1, Module.FRONT), (2, Module.MID), (3, Module.REAR))
        for i, side in enumerate((Side.RIGHT, Side.LEFT))
    ]


def drive(
    handler: Callable[[], Awaitable[None]],
    seconds: float,
    every: Callable[[], None] | None = None,
    rate: float = 50.0,
) -> None:
    """Call ``handler`` at ``rate`` for ``seconds`` of virtual time; ``every`` after each."""

    async def main() -> None:
        loop = asyncio.get_running_loop()
        end = loop.time() + seconds
        k = 0
        while loop.time() < end:
            await handler()
            if every is not None:
                every()
            k += 1
            await asyncio.sleep(max(0.0, k / rate - loop.time()))

    run_virtual(main())
