"""The simulated robot's plant: the slave nodes and their joints, served on one loop, and an
observer that records what no master could see.

Theory of operation
-------------------
Everything the real robot would run on separate processors runs here in one event loop,
talking only through the bytes of one :class:`~hexotica.devices.SimBus` line at the robot
description's baud rate (:func:`hexotica.node.simulated.simulated_robot` assembles it):

- one :func:`~hexotica.node.slave.simulated_slave` per ``[[slaves]]`` entry, each with its
  legs' trajectory (100 Hz) and PD (1 kHz) tasks over simulated joints;
- a :class:`Simulation` beside them: it serves the slaves, and its observer (50 Hz) records
  the feet's true positions (forward kinematics of the simulated joints' angles), the true pose
  of the body they carry (:func:`~hexotica.control.odometry.feet_step` from one sample to the
  next), the static stability margin, and every error a slave latches.

It knows nothing of the master: a slave node that dies is reported through the failure
callback :meth:`Simulation.start` is given. Time is the loop's, so on a virtual loop a seed
replays exactly.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from hexotica.control import body
from hexotica.control.body import Pose
from hexotica.control.description import LegId, RobotDescription
from hexotica.control.kinematics import LegKinematics
from hexotica.control.leg import Leg
from hexotica.control.odometry import feet_step
from hexotica.control.stability import stability_margin
from hexotica.devices import SimBus
from hexotica.devices.plant import JointPlant
from hexotica.node.slave import SlaveNode
from hexotica.node.telemetry import JointSample, SimTruth
from hexotica.proto import ErrorRecord, Severity
from hexotica.runtime import FixedRateTask

if TYPE_CHECKING:
    from hexotica.node.physics import MujocoPlant

#: the joints of a leg, hip outward
JOINTS = ("coxa", "femur", "tibia")


@dataclass
class Observation:
    """The observer's samples: times, and per leg the true foot position (leg frame, m)."""

    t: list[float] = field(default_factory=list)
    feet: list[list[tuple[float, float, float]]] = field(default_factory=list)
    #: errors the slaves latched, as they appeared: (time, leg name, record)
    errors: list[tuple[float, str, ErrorRecord]] = field(default_factory=list)
    #: the true pose of the body at each sample: (t, x, y, heading), start frame
    poses: list[tuple[float, float, float, float]] = field(default_factory=list)
    #: the static stability margin at each sample (m; NaN until the feet first hold the body
    #: up: before that it rests on its belly)
    margins: list[float] = field(default_factory=list)
    #: with physics, the body at each sample: (t, height, roll, pitch, fastest stance foot's
    #: slip (m/s; NaN: no foot down), feet on the floor, the body on the floor)
    bodies: list[tuple[float, float, float, float, float, int, bool]] = field(
        default_factory=list)

    def __repr__(self) -> str:
        return f"Observation({len(self.t)} samples, {len(self.errors)} errors)"


class Simulation:
    """The simulated side of a :func:`~hexotica.node.simulated.simulated_robot`: the bus, the
    slave nodes and their joints, and the observer (see the module docstring)."""

    def __init__(self, desc: RobotDescription, bus: SimBus, *, observe_hz: float = 50.0,
                 physics: MujocoPlant | None = None) -> None:
        self.desc = desc
        self.bus = bus
        self.nodes: list[SlaveNode] = []
        #: the simulated joints by leg, in the master's leg order (for fault injection)
        self.joints: list[list[JointPlant]] = []
        #: the MuJoCo world the joints are in, or None (the kinematic plant)
        self.physics = physics
        self.ids: list[LegId] = []
        self.names: list[str] = []
        self.observation = Observation()
        self.observe_hz = observe_hz
        self._kin = LegKinematics(desc.leg.geometry)
        #: a foot below this is on the ground: the lowest via point, plus what "in position"
        #: allows (a foot reported down may still be that far above it), plus a millimetre
        self.ground_z = (min(p[2] for p in desc.leg.via_points)
                         + desc.leg.in_position_tolerance + 0.001)
        self._last_error: list[tuple[int, int]] = []
        self._serving: list[asyncio.Task[None]] = []
        self._observer: FixedRateTask | None = None
        self._observing: asyncio.Task[None] | None = None
        self._on_failure: Callable[[str], None] | None = None
        self._diverged_reported = False
        self._pose = (0.0, 0.0, 0.0, 0.0)
        self._prev: list[tuple[float, float, float]] | None = None
        self._stood = False
        self.t0 = 0.0

    def add(self, node: SlaveNode, joints: Sequence[Sequence[JointPlant]]) -> None:
        """Add a slave node and its legs' joints (in the node's leg order)."""
        self.nodes.append(node)
        self.joints += [list(leg) for leg in joints]
        for leg in node.legs:
            self.ids.append(LegId(leg.module, leg.side))
            self.names.append(f"{leg.module.value} {leg.side.value}")
        self._last_error = [(0, 0)] * len(self.names)

    def start(self, on_failure: Callable[[str], None]) -> None:
        """Serve every slave and start observing, on the running loop; a slave node that dies
        calls ``on_failure(why)`` (the robot's :meth:`~hexotica.node.robot.Robot.fail`)."""
        self._on_failure = on_failure
        loop = asyncio.get_running_loop()
        self.t0 = loop.time()
        self._pose = (self.t0, 0.0, 0.0, 0.0)
        if self.physics is not None:
            self.physics.start(self.ids)
        for node in self.nodes:
            task = loop.create_task(node.serve(), name=f"slave {node.address}")
            task.add_done_callback(self._slave_done)
            self._serving.append(task)
        self._observer = FixedRateTask(self._observe, self.observe_hz, name="observer")
        self._observing = self._observer.start()

    def _slave_done(self, task: asyncio.Task[None]) -> None:
        if task.cancelled() or self._on_failure is None:
            return
        exc = task.exception()
        if exc is not None:
            self._on_failure(f"{task.get_name()} died: {exc!r}")

    async def close(self) -> None:
        """Stop observing; wait (briefly) for the slaves to QUIT, then cancel what is left."""
        if self._observer is not None:
            self._observer.stop()
        if self._serving:
            await asyncio.wait(self._serving, timeout=1.0)
        for t in [*self._serving, *([self._observing] if self._observing else [])]:
            t.cancel()
        await asyncio.gather(*self._serving, *([self._observing] if self._observing else []),
                             return_exceptions=True)

    @property
    def pose(self) -> Pose:
        """Where the simulated feet really carried the body (start frame, REP 103)."""
        _, x, y, h = self._pose
        return Pose(x, y, body.wrap(h))

    def feet(self) -> list[tuple[float, float, float]]:
        """The true foot positions now, body frame, in leg order."""
        return [body.to_body(self.desc, ident, self._kin.forward(*(j.angle for j in leg)))
                for ident, leg in zip(self.ids, self.joints, strict=True)]

    def truth(self) -> SimTruth:
        """The ground truth now (see :class:`~hexotica.node.telemetry.SimTruth`)."""
        feet = self.feet()
        body_truth = self.physics.body() if self.physics is not None else None
        # with physics, a foot is on the ground when it touches the floor (so the recording's
        # and the page's feet on the ground are the physical ones)
        ground = ([p[2] < self.ground_z for p in feet] if body_truth is None
                  else list(body_truth.contacts))
        joints = []
        for name, leg, node_leg in zip(self.names, self.joints, self._legs(), strict=True):
            for j, joint in enumerate(leg):
                joints.append(JointSample(
                    f"{name} {JOINTS[j]}", float(node_leg.jt_angle[j]), joint.angle,
                    joint.velocity, joint.word))
        margin = stability_margin([p[:2] for p, g in zip(feet, ground, strict=True) if g])
        pose = self.pose if body_truth is None else body_truth.pose
        return SimTruth(pose, tuple(feet), tuple(ground), tuple(joints), margin, body_truth)

    def tipped(self) -> str | None:
        """With physics: why the body tipped over during the walk (the first sample that did),
        or None."""
        from hexotica.node.physics import TIP_LIMIT

        why = []
        for t, z, roll, pitch, _, _, touching in self.observation.bodies:
            if touching:
                why.append(f"the body touched the floor at {t:.2f} s (height {z * 100:.1f} cm)")
                break
            if abs(roll) > TIP_LIMIT or abs(pitch) > TIP_LIMIT:
                why.append(f"the body tipped over at {t:.2f} s: roll {math.degrees(roll):+.1f} "
                           f"deg, pitch {math.degrees(pitch):+.1f} deg (limit "
                           f"{math.degrees(TIP_LIMIT):.0f})")
                break
        if self.physics is not None and self.physics.world.diverged is not None:
            why.append(self.physics.world.diverged)
        return "; ".join(why) or None

    def _observe_body(self, t: float, now: float) -> None:
        assert self.physics is not None
        diverged = self.physics.world.diverged
        if diverged is not None and not self._diverged_reported and self._on_failure is not None:
            self._diverged_reported = True
            self._on_failure(diverged)  # nothing after this instant is physics
        b = self.physics.body()
        self._pose = (now, b.pose.x, b.pose.y, b.pose.heading)
        slips = [v for v in b.slip if not math.isnan(v)]
        self.observation.bodies.append((t, b.height, b.roll, b.pitch,
                                        max(slips) if slips else math.nan, sum(b.contacts),
                                        b.body_on_floor))

    def _legs(self) -> list[Leg]:
        return [leg for node in self.nodes for leg in node.legs]

    def _observe(self) -> None:
        loop = asyncio.get_running_loop()
        now = loop.time()
        obs = self.observation
        t = now - self.t0
        forward = self._kin.forward  # the three angles read in order, as before (no generator)
        leg_feet = [forward(a.angle, b.angle, c.angle) for a, b, c in self.joints]
        obs.t.append(t)
        obs.feet.append(leg_feet)
        feet = [body.to_body(self.desc, ident, p)
                for ident, p in zip(self.ids, leg_feet, strict=True)]
        if self.physics is not None:
            self._observe_body(t, now)
        elif self._prev is not None:
            self._pose = feet_step(self._pose, self._prev, feet, now, self.ground_z)
        self._prev = feet
        obs.poses.append((t, self._pose[1], self._pose[2], self._pose[3]))
        margin = stability_margin([p[:2] for p in feet if p[2] < self.ground_z])
        if not self._stood:  # the body rests on its belly until its feet first hold it up
            self._stood = margin > 0
        obs.margins.append(margin if self._stood else math.nan)
        i = 0
        for node in self.nodes:
            for leg in node.legs:
                rec = leg.errors.record
                key = (rec.num, int(rec.severity))
                if rec.severity != Severity.NONE and key != self._last_error[i]:
                    obs.errors.append((t, self.names[i], rec))
                self._last_error[i] = key
                i += 1
