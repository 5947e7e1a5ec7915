"""The seed's two leg interrupts, ``leg_handler`` and ``leg_handler_pid``, as fixed-rate tasks.

A slave's :class:`LegHandlers` owns its legs' two periodic jobs: the trajectory tick (100 Hz by
default) and the PD tick (1 kHz), both :class:`~hexotica.runtime.FixedRateTask` s with plain
callable steps (the runtime's cheap path: a timer callback, no coroutine per tick). Both read
time from the running loop only, so they run alike on the real, precise and virtual loops.
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence

from hexotica.control.leg import Leg
from hexotica.runtime import FixedRateTask


class LegHandlers:
    """``leg_handler`` and ``leg_handler_pid`` for a set of legs."""

    def __init__(self, legs: Sequence[Leg], trajectory_hz: float, pd_hz: float) -> None:
        self.legs = list(legs)
        self.trajectory = FixedRateTask(self.leg_handler, trajectory_hz, name="leg_handler")
        self.pd = FixedRateTask(self.leg_handler_pid, pd_hz, name="leg_handler_pid")
        self._tasks: list[asyncio.Task[None]] = []

    def leg_handler(self) -> None:
        """Seed ``leg_handler``: step each leg through its via points or to its desired
        position, and run its error monitors."""
        for leg in self.legs:
            leg.trajectory_tick()

    def leg_handler_pid(self) -> None:
        """Seed ``leg_handler_pid``: the PD loop of every moving leg."""
        for leg in self.legs:
            leg.pd_tick()

    def start(self) -> list[asyncio.Task[None]]:
        """Start both tasks on the running loop; returns their asyncio tasks."""
        self._tasks = [self.trajectory.start(), self.pd.start()]
        return self._tasks

    async def stop(self) -> None:
        """Stop both tasks, wait for them, and brake every leg."""
        self.trajectory.stop()
        self.pd.stop()
        if self._tasks:
            await asyncio.gather(*self._tasks, return_exceptions=True)
            self._tasks = []
        for leg in self.legs:
            leg.stop()
