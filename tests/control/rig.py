"""A slave's legs on simulated joints, for tests on virtual time."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass

from hexotica.control import description
from hexotica.control.description import RobotDescription
from hexotica.control.handlers import LegHandlers
from hexotica.control.kinematics import forward
from hexotica.control.leg import Leg
from hexotica.control.simulated import simulated_backend
from hexotica.devices import SimJoint


@dataclass
class Rig:
    desc: RobotDescription
    legs: list[Leg]
    joints: list[list[SimJoint]]
    handlers: LegHandlers

    def true_foot(self, leg: int) -> tuple[float, float, float]:
        """Where the foot really is (the plant's angles, no pot in between)."""
        p = forward(self.desc.leg.geometry, [j.angle for j in self.joints[leg]])
        return (float(p[0]), float(p[1]), float(p[2]))

    async def until(self, cond: Callable[[], bool], within: float, step: float = 0.01) -> float:
        """Virtual seconds until ``cond()`` holds (checked every ``step``), or inf."""
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        while loop.time() - t0 < within:
            if cond():
                return loop.time() - t0
            await asyncio.sleep(step)
        return math.inf


def make_rig(
    n_legs: int = 2, address: int = 1, desc: RobotDescription | None = None, seed: int = 0
) -> Rig:
    """Legs and handlers on the running loop's clock; the handlers are not started."""
    loop = asyncio.get_running_loop()
    desc = desc or description.load()
    backend, joints = simulated_backend(desc, n_legs, loop.time, seed)
    ids = description.leg_ids_for(desc, address, n_legs)
    legs = [Leg(i, ids[i], desc, backend, loop.time) for i in range(n_legs)]
    handlers = LegHandlers(legs, desc.control.trajectory_hz, desc.control.pd_hz)
    return Rig(desc, legs, joints, handlers)
