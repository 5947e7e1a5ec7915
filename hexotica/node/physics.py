"""``--physics mujoco``: the simulated robot's joints in one MuJoCo world, and its ground truth.

Theory of operation
-------------------
:class:`MujocoPlant` is the joint plant of a whole simulated robot: one
:class:`~hexotica.devices.physics.PhysicsWorld` built from the robot description's MJCF
(:func:`hexotica.control.mjcf.mjcf`), started in its ``stand`` keyframe, and for each slave a
:class:`~hexotica.devices.physics.PhysicsBackend` over the hinges of the legs it drives (local
leg ``i`` on chip select ``i``, joint ``j`` ADC and motor device ``j``, as for the kinematic
plant). The slaves, the bus, the master and the gait are those of the kinematic simulation;
only what is behind the motor words and the pots differs. :func:`plant_for` turns the
``physics`` name (``None`` or ``"mujoco"``) into a plant.

The :class:`~hexotica.node.simulation.Simulation` asks it for the truth
(:meth:`MujocoPlant.body`, a :class:`~hexotica.node.telemetry.BodyTruth`): the free body's pose
in the frame it stood in when the simulation started, its height, roll and pitch, the feet that
touch the floor and how fast each slides on it (the horizontal speed of the foot sphere's
centre). A walk **tips** (:meth:`MujocoPlant.tipped`) when the roll or the pitch passes
:data:`TIP_LIMIT` or the body touches the floor.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from hexotica.control import body as body_frame
from hexotica.control.body import Pose
from hexotica.control.description import LegId, RobotDescription, leg_ids_for
from hexotica.control.mjcf import BODY_GEOM, FLOOR, STAND_KEY, foot_name, joint_name, mjcf
from hexotica.control.simulated import joint_params, neutral_posture
from hexotica.devices import ByteStream, seeds
from hexotica.devices.physics import PhysicsBackend, PhysicsJoint, PhysicsWorld
from hexotica.node.slave import SlaveNode, slave_on
from hexotica.node.telemetry import BodyTruth
from hexotica.runtime import virtual_clock_of

#: the physics engines ``physics=`` names (None: the kinematic plant)
PHYSICS = ("mujoco",)
#: roll or pitch past this (rad, 20 degrees) and the walk has tipped over
TIP_LIMIT = math.radians(20.0)


class MujocoPlant:
    """The joints of one simulated robot in one MuJoCo world (see the module docstring);
    make it inside the running loop, whose clock the world follows."""

    def __init__(self, desc: RobotDescription, clock: Callable[[], float]) -> None:
        self.desc = desc
        self.world = PhysicsWorld(mjcf(desc), clock, keyframe=STAND_KEY, floor=FLOOR,
                                  body=BODY_GEOM, fast_clock=virtual_clock_of(clock))
        self._origin = (0.0, 0.0, 0.0)
        self._ids: tuple[LegId, ...] = ()
        self._sites: list[int] = []
        self._geoms: list[int] = []

    def __call__(self, ids: Sequence[LegId], seed: int, address: int = 0) -> tuple[
            PhysicsBackend, list[list[PhysicsJoint]]]:
        """A backend over the hinges of legs ``ids`` (local leg order, on slave ``address``),
        and its joints by leg; the pots' noise is seeded as the kinematic plant's (a stream of
        its own per slave, leg and joint: :func:`hexotica.devices.seeds.stream`)."""
        backend = PhysicsBackend()
        q = neutral_posture(self.desc)
        joints: list[list[PhysicsJoint]] = []
        for i, ident in enumerate(ids):
            row = []
            for j in range(3):
                name = joint_name(ident, j)
                joint = self.world.joint(name, name, joint_params(self.desc, j, q[j]),
                                         seeds.stream(seed, "pot", address, i, j),
                                         self.desc.physics.brake_torque)
                backend.add_joint(i, j, j, joint)
                row.append(joint)
            joints.append(row)
        return backend, joints

    def slave(self, stream: ByteStream, address: int, seed: int) -> tuple[
            SlaveNode, list[list[PhysicsJoint]]]:
        """:func:`~hexotica.node.slave.simulated_slave` on this world's joints."""
        ids = leg_ids_for(self.desc, address)
        backend, joints = self(ids, seed, address)
        return slave_on(stream, self.desc, address, ids, backend), joints

    def start(self, ids: Sequence[LegId]) -> None:
        """Take the body's pose now as the start frame; ``ids`` is the leg order of the truth."""
        x, y, _, _, _, yaw = self.world.body_pose()
        self._origin = (x, y, yaw)
        self._ids = tuple(ids)
        self._sites = self.world.site_ids([foot_name(i) for i in ids])
        self._geoms = self.world.geom_ids([foot_name(i) for i in ids])

    def pose(self) -> tuple[float, float, float]:
        """The body's x, y (m) and heading (rad, unwrapped) in the start frame."""
        x, y, _, _, _, yaw = self.world.body_pose()
        ox, oy, oyaw = self._origin
        c, s = math.cos(oyaw), math.sin(oyaw)
        dx, dy = x - ox, y - oy
        return c * dx + s * dy, -s * dx + c * dy, yaw - oyaw

    def body(self) -> BodyTruth:
        """The ground truth now (see the module docstring)."""
        world = self.world
        _, _, z, roll, pitch, _ = world.body_pose()
        x, y, heading = self.pose()
        touching = world.floor_contacts()
        contacts = tuple(g in touching for g in self._geoms)
        slip = tuple(math.hypot(*world.site_speed(s)[:2]) if c else math.nan
                     for s, c in zip(self._sites, contacts, strict=True))
        return BodyTruth(Pose(x, y, body_frame.wrap(heading)), z, roll, pitch, contacts, slip,
                         world.body_on_floor(touching))

    @staticmethod
    def tipped(truth: BodyTruth) -> str | None:
        """Why the body has tipped over, or None."""
        if truth.body_on_floor:
            return f"the body touched the floor (height {truth.height * 100:.1f} cm)"
        if abs(truth.roll) > TIP_LIMIT or abs(truth.pitch) > TIP_LIMIT:
            return (f"the body tipped over: roll {math.degrees(truth.roll):+.1f} deg, pitch "
                    f"{math.degrees(truth.pitch):+.1f} deg (limit "
                    f"{math.degrees(TIP_LIMIT):.0f})")
        return None


def plant_for(physics: str | None, desc: RobotDescription,
              clock: Callable[[], float]) -> MujocoPlant | None:
    """The plant ``physics`` names: None for the kinematic joints, a :class:`MujocoPlant` for
    ``"mujoco"``; ValueError for another name."""
    if physics is None:
        return None
    if physics not in PHYSICS:
        raise ValueError(f"unknown physics {physics!r}; one of {', '.join(PHYSICS)}")
    return MujocoPlant(desc, clock)
