"""The seed's two leg interrupts, ``leg_handler`` and ``leg_handler_pid``, as fixed-rate tasks.

A slave's :class:`LegHandlers` owns its legs' two periodic jobs: the trajectory tick (100 Hz by
default) and the PD tick (1 kHz), both :class:`~hexotica.runtime.FixedRateTask` s with plain
callable steps (the runtime's cheap path: a timer callback, no coroutine per tick). Both read
time from the running loop only, so they run alike on the real, precise and virtual loops.

Supervision: :meth:`LegHandlers.run` runs the two ticks in one :class:`asyncio.TaskGroup`, as a
unit. A tick whose step raises ends its task with the error; the group then cancels the other
tick and :meth:`~LegHandlers.run` raises an :class:`ExceptionGroup` holding it (a half-alive
controller, PD without trajectory, is worse than none). On any exit (stop, error,
cancellation) every leg is braked. The owner (the slave node) decides what a dead loop means
on the bus.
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
        self._task: asyncio.Task[None] | None = None
        self._active = False  # run() is running, or start() has scheduled it
        self._stopping = False  # halt() came while active

    def leg_handler(self) -> None:
        """Seed ``leg_handler``: step each leg through its via points or to its desired
        position, and run its error monitors."""
        for leg in self.legs:
            leg.trajectory_tick()

    def leg_handler_pid(self) -> None:
        """Seed ``leg_handler_pid``: the PD loop of every moving leg."""
        for leg in self.legs:
            leg.pd_tick()

    async def run(self) -> None:
        """Run both ticks, supervised, until :meth:`halt` (or :meth:`stop`); brakes every leg
        on the way out. A step's error cancels the other tick and is raised in an
        :class:`ExceptionGroup` (module docstring); cancellation cancels both ticks."""
        self._active = True
        try:
            async with asyncio.TaskGroup() as group:
                for tick in (self.trajectory, self.pd):
                    group.create_task(self._run_tick(tick), name=tick.name)
        finally:
            self._active = self._stopping = False
            self.brake()

    async def _run_tick(self, tick: FixedRateTask) -> None:
        # halt() before this task's first step: FixedRateTask.stop() would not see a task that
        # has not begun, so the flag is checked here, in the same step as run() starts.
        if not self._stopping:
            await tick.run()

    def start(self) -> asyncio.Task[None]:
        """Start :meth:`run` as a task on the running loop and return it."""
        self._active = True
        self._task = asyncio.get_running_loop().create_task(self.run(), name="leg handlers")
        return self._task

    def halt(self) -> None:
        """Ask both ticks to stop after the running step (:meth:`run` then returns)."""
        self._stopping = self._active
        self.trajectory.stop()
        self.pd.stop()

    async def stop(self) -> None:
        """Halt the task :meth:`start` started, wait for it, and brake every leg; raises what
        the ticks raised, if they failed."""
        self.halt()
        task, self._task = self._task, None
        try:
            if task is not None:
                await task
        finally:
            self.brake()

    def brake(self) -> None:
        """Stop every leg (seed ``leg_stop``: motors braked, flags cleared)."""
        for leg in self.legs:
            leg.stop()
