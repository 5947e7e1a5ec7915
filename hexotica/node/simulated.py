"""The simulated robot, assembled: a SimBus, one simulated slave per ``[[slaves]]`` entry, the
bus master and a :class:`~hexotica.node.robot.Robot` over it, and the plant's
:class:`~hexotica.node.simulation.Simulation` beside them.

The two halves meet only through callbacks: the Robot takes the simulation's ground truth
(``truth``, for its snapshots) and keeps the Simulation as ``robot.sim`` for the application;
the Simulation takes the Robot's :meth:`~hexotica.node.robot.Robot.fail` (a slave node that
dies fails the robot). The seed drives every random stream: the bus faults, the pots' noise
and the master's first sequence number.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Sequence
from contextlib import asynccontextmanager
from pathlib import Path

from hexotica.control import description
from hexotica.control.description import RobotDescription
from hexotica.devices import BusFaults, SimBus, seeds
from hexotica.devices.plant import JointPlant
from hexotica.node.bus_master import BusPolicy
from hexotica.node.physics import plant_for
from hexotica.node.robot import DEFAULT_RATE, Robot
from hexotica.node.simulation import Simulation
from hexotica.node.slave import simulated_slave

#: the master's reply margin on the simulated line: the wire formula is exact there, and what
#: is left is the loop's own scheduling (the 20 ms default is for USB adapters' latency)
SIM_MARGIN = 0.002
#: ... and on the real clock, where the slaves' and the master's own scheduling on a busy machine
#: is what the margin covers (the same allowance as a USB adapter's)
SIM_MARGIN_REALTIME = 0.020


def sim_margin() -> float:
    """The reply margin a simulated robot uses on the running loop: :data:`SIM_MARGIN` on
    virtual time, :data:`SIM_MARGIN_REALTIME` on a real clock."""
    from hexotica.runtime import VirtualEventLoop

    loop = asyncio.get_running_loop()
    return SIM_MARGIN if isinstance(loop, VirtualEventLoop) else SIM_MARGIN_REALTIME


@asynccontextmanager
async def simulated_robot(
    *,
    seed: int = 0,
    robot: RobotDescription | str | Path | None = None,
    faults: BusFaults | str | None = None,
    rate: float = DEFAULT_RATE,
    observe_hz: float = 50.0,
    margin: float | None = None,
    give_up: float | None = None,
    physics: str | None = None,
) -> AsyncIterator[Robot]:
    """A :class:`Robot` whose slaves are simulated on the running loop: a
    :class:`~hexotica.devices.SimBus` at the description's baud (with ``faults``, a
    :class:`~hexotica.devices.BusFaults` or its text form), one simulated slave per
    ``[[slaves]]`` entry, the master. Virtual time under :func:`hexotica.runtime.run_virtual`
    (as fast as the CPU allows; the same seed replays exactly), real time under
    :func:`hexotica.runtime.run_precise`. ``robot.sim`` is the simulation (ground truth).
    On exit the robot brakes, QUITs the slaves and the bus closes. ``physics="mujoco"`` puts
    the joints in a MuJoCo world (:mod:`hexotica.node.physics`; the ``physics`` extra)."""
    bot = build_simulated_robot(seed=seed, robot=robot, faults=faults, rate=rate,
                                observe_hz=observe_hz, margin=margin, give_up=give_up,
                                physics=physics)
    async with run_simulated(bot):
        yield bot


def build_simulated_robot(
    *,
    seed: int = 0,
    robot: RobotDescription | str | Path | None = None,
    faults: BusFaults | str | None = None,
    rate: float = DEFAULT_RATE,
    observe_hz: float = 50.0,
    margin: float | None = None,
    gait: str = "tripod",
    give_up: float | None = None,
    physics: str | None = None,
) -> Robot:
    """The parts of :func:`simulated_robot`, not yet running (call in the running loop; then
    ``async with run_simulated(robot)``)."""
    desc = robot if isinstance(robot, RobotDescription) else description.load(robot)
    line_faults = BusFaults.parse(faults) if isinstance(faults, str) else faults
    bus = SimBus(desc.baud, faults=line_faults or BusFaults(), rng=seeds.stream(seed, "bus"))
    plant = plant_for(physics, desc, asyncio.get_running_loop().time)
    sim = Simulation(desc, bus, observe_hz=observe_hz, physics=plant)
    for spec in desc.slaves:
        stream = bus.attach(f"slave{spec.address}")
        joints: Sequence[Sequence[JointPlant]]
        node, joints = (simulated_slave(stream, desc, spec.address, seed=seed) if plant is None
                        else plant.slave(stream, spec.address, seed))
        sim.add(node, joints)
    policy = BusPolicy.from_description(desc, margin=sim_margin() if margin is None else margin,
                                        give_up=give_up)
    master = policy.master(bus.attach("master"), seq_start=seeds.derive(seed, "seq") % 256)
    return Robot(master, desc, rate=rate, quit_on_close=True, sim=sim, truth=sim.truth,
                 gait=gait)


@asynccontextmanager
async def run_simulated(bot: Robot) -> AsyncIterator[Robot]:
    """Serve the simulated slaves of ``bot`` (from :func:`build_simulated_robot`), run the
    robot, and on exit brake it, QUIT the slaves and close the bus."""
    sim = bot.sim
    if sim is None:
        raise ValueError("run_simulated needs a robot from build_simulated_robot")
    sim.start(bot.fail)
    try:
        async with bot:
            yield bot
    finally:
        await sim.close()
        sim.bus.close()
