"""The whole robot in one process: a simulated bus, the slaves, the master and a gait.

Theory of operation
-------------------
Everything the real robot would run on separate processors runs here in one event loop,
talking only through the bytes of one :class:`~hexotica.devices.SimBus` line at the robot
description's baud rate (:func:`hexotica.node.robot.simulated_robot` builds it):

- one :func:`~hexotica.node.slave.simulated_slave` per ``[[slaves]]`` entry, each with its
  legs' trajectory (100 Hz) and PD (1 kHz) tasks over simulated joints;
- the master: a :class:`~hexotica.node.robot.Robot` (BusMaster, LegInfo, the gait at 50 Hz);
- a :class:`Simulation` beside them: it serves the slaves, and its observer (50 Hz) records
  what no master could see: the feet's true positions (forward kinematics of the simulated
  joints' angles), the true pose of the body they carry (:func:`~hexotica.control.odometry.
  feet_step` from one sample to the next), the static stability margin, and every error a
  slave latches.

Time is the loop's, so on a virtual loop (the default of ``hexotica walk``) the walk runs as fast
as the CPU allows and a seed replays exactly: the pots' noise, the bus faults and the master's
first sequence number all derive from it.

:class:`RobotSim` is the batch walk of ``hexotica walk``: walk (or drive, with ``turn``) for
``seconds``, then ask every leg's status (the master's view of what is latched) and leave the
robot, which brakes and QUITs the slaves. A failure of the robot (a phase that timed out, a leg
fault, a slave given up) ends the walk early; it is kept in :attr:`WalkResult.failure`.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from hexotica.control import body
from hexotica.control.description import LegId, RobotDescription
from hexotica.control.gait import GaitBase
from hexotica.control.gaits import GAITS, WALKING_GAITS
from hexotica.control.kinematics import LegKinematics
from hexotica.control.latch import display
from hexotica.control.leg import Leg
from hexotica.control.leg_info import LegFault
from hexotica.control.odometry import feet_step, path_length
from hexotica.control.stability import stability_margin
from hexotica.devices import BusFaults, BusStats, JointFault, SimBus
from hexotica.devices.plant import JointPlant
from hexotica.node.bus_master import MasterStats
from hexotica.node.slave import SlaveNode
from hexotica.node.telemetry import JointSample, Pose, SimTruth
from hexotica.proto import ErrorRecord, Message, Severity
from hexotica.proto.wire import DEFAULT_GIVE_UP
from hexotica.runtime import FixedRateTask

if TYPE_CHECKING:
    from hexotica.node.physics import MujocoPlant
    from hexotica.node.robot import Robot

#: the stance (body) speed each gait walks at unless told otherwise, mm/s
DEFAULT_SPEED = {name: GAITS[name].default_speed for name in WALKING_GAITS}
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
JOINTS = ("coxa", "femur", "tibia")
#: odometry and the simulated feet disagree grossly when their end points are further apart than
#: this (m) and than this share of the distance moved: the walk then fails
DISAGREE_M = 0.05
DISAGREE_SHARE = 0.5


@dataclass(frozen=True)
class JointFaultAt:
    """A fault to inject into one simulated joint at a time of the walk: ``"MID LEFT"``,
    joint 0..2 (coxa, femur, tibia), a :class:`~hexotica.devices.JointFault`, seconds."""

    leg: str
    joint: int
    fault: JointFault
    at: float

    @classmethod
    def parse(cls, text: str) -> JointFaultAt:
        """``"LEG:JOINT:FAULT@SECONDS"``, e.g. ``"MID LEFT:tibia:dead_motor@5"``; ValueError
        saying what is wrong."""
        where, at_sep, when = text.rpartition("@")
        parts = where.split(":")
        if not at_sep or len(parts) != 3:
            raise ValueError(f"{text!r}: expected LEG:JOINT:FAULT@SECONDS, "
                             f"e.g. 'MID LEFT:tibia:dead_motor@5'")
        leg, joint, fault = (x.strip() for x in parts)
        leg = " ".join(leg.upper().split())
        if joint.lower() not in JOINTS:
            raise ValueError(f"{text!r}: joint {joint!r} is not one of {', '.join(JOINTS)}")
        names = [f.name.lower() for f in JointFault if f.name and f is not JointFault.NONE]
        if fault.lower() not in names:
            raise ValueError(f"{text!r}: fault {fault!r} is not one of {', '.join(names)}")
        try:
            seconds = float(when)
        except ValueError:
            raise ValueError(f"{text!r}: {when!r} is not a number of seconds") from None
        if not (math.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"{text!r}: the time must be finite and >= 0")
        return cls(leg, JOINTS.index(joint.lower()), JointFault[fault.upper()], seconds)

    def __str__(self) -> str:
        name = self.fault.name.lower() if self.fault.name else str(self.fault)
        return f"{self.leg}:{JOINTS[self.joint]}:{name}@{self.at:g}"


@dataclass(frozen=True)
class WalkConfig:
    """What to walk: gait, simulated seconds, direction (rad), stance speed (mm/s), turn rate
    (rad/s, counter-clockwise; 0 walks straight), seed, bus faults."""

    gait: str = "tripod"
    seconds: float = 10.0
    alpha: float = 0.0
    speed: float | None = None  # None: DEFAULT_SPEED[gait]
    seed: int = 0
    faults: BusFaults = field(default_factory=BusFaults)
    handler_hz: float = 50.0
    observe_hz: float = 50.0
    turn: float = 0.0
    #: joint faults to inject: (leg name, joint 0..2, fault, at seconds)
    joint_faults: tuple[JointFaultAt, ...] = ()
    #: the master's reply margin (s; None: sim_margin()) and its give-up silence (s; None: the
    #: description's ``bus.give_up``; 0: give up after one request's attempts)
    margin: float | None = None
    give_up: float | None = None
    #: the joints' plant: None kinematic, "mujoco" a MuJoCo world (hexotica.node.physics)
    physics: str | None = None

    @property
    def stance_speed(self) -> float:
        return DEFAULT_SPEED[self.gait] if self.speed is None else self.speed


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
    """The simulated side of a :func:`~hexotica.node.robot.simulated_robot`: the bus, the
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
        self._robot: Robot | None = None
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

    def start(self, robot: Robot) -> None:
        """Serve every slave and start observing, on the running loop."""
        self._robot = robot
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
        if task.cancelled() or self._robot is None:
            return
        exc = task.exception()
        if exc is not None:
            self._robot.fail(f"{task.get_name()} died: {exc!r}")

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
        if diverged is not None and self._robot is not None and self._robot.failure is None:
            self._robot.fail(diverged)  # nothing after this instant is physics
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


@dataclass
class WalkResult:
    """Everything a walk produced; :meth:`summary` is the part that replays exactly. Times
    count from the start of the walk, whatever the loop's clock."""

    config: WalkConfig
    desc: RobotDescription
    gait: GaitBase
    sim_seconds: float
    wall_seconds: float
    bus: BusStats
    master: MasterStats
    observation: Observation
    warnings: int  # WARNINGs the master heard in SND_STATUS
    recoveries: int  # moves LegInfo re-sent because a slave had lost them
    latched_at_end: list[tuple[str, ErrorRecord]]
    failure: str | None = None
    #: odometry: (t, x, y, heading) in the start frame, from the commanded strokes
    poses: list[tuple[float, float, float, float]] = field(default_factory=list)
    #: the master's reply margin (s)
    reply_margin: float = SIM_MARGIN
    #: legs taken out of service: (time, leg name, why)
    legs_lost: list[tuple[float, str, str]] = field(default_factory=list)
    #: the master's give-up silence (s)
    give_up: float = DEFAULT_GIVE_UP
    #: each slave's executions by (seq, request), by address: for the exactly-once check
    executions: dict[int, Counter[tuple[int, Message]]] = field(default_factory=dict)

    def __repr__(self) -> str:  # short: a long walk's fields are megabytes of samples
        return (f"WalkResult({self.config.gait}, {self.sim_seconds:.2f} s, "
                f"{self.distance * 100:.1f} cm, failure={self.failure!r})")

    @property
    def names(self) -> list[str]:
        return self.gait.log.names

    @property
    def stroke(self) -> float:
        """The stance stroke, via 0 to via 1 (m)."""
        return math.dist(self.desc.leg.via_points[0], self.desc.leg.via_points[1])

    @property
    def distance(self) -> float:
        """Odometry: the length of the body's track from the stance strokes the master
        commanded (m; :class:`~hexotica.control.odometry.Odometer`)."""
        return path_length(self.poses)

    @property
    def pose(self) -> Pose:
        """Odometry at the end of the walk."""
        _, x, y, h = self.poses[-1] if self.poses else (0.0, 0.0, 0.0, 0.0)
        return Pose(x, y, body.wrap(h))

    @property
    def plant_pose(self) -> Pose:
        """Where the simulated feet carried the body by the end of the walk."""
        _, x, y, h = self.observation.poses[-1] if self.observation.poses else (0, 0, 0, 0)
        return Pose(x, y, body.wrap(h))

    def plant_distance(self) -> float:
        """The length of the body's track from the simulated feet (see :meth:`plant_series`)."""
        return path_length(self.observation.poses)

    def odometry_series(self) -> list[tuple[float, float]]:
        """``(time, track length so far)`` from the commanded strokes."""
        return _lengths(self.poses)

    def plant_series(self) -> list[tuple[float, float]]:
        """``(time, track length so far)`` from the simulated feet: between two samples the
        body moves with the rigid motion that best explains the feet on the ground in both. A
        check on :attr:`distance`, which only knows what the master commanded."""
        return _lengths(self.observation.poses)

    @property
    def min_stability_margin(self) -> float:
        """The smallest static stability margin observed once the feet first held the body up
        (m); negative: it would have fallen. NaN if it never stood."""
        return min((m for m in self.observation.margins if not math.isnan(m)), default=math.nan)

    def body_figures(self) -> dict[str, object] | None:
        """With physics: the body's height (m) and tilt (deg) over the walk once its feet
        first held it up, and the stance feet's slip (m/s); None without physics."""
        bodies = self.observation.bodies
        if not bodies:
            return None
        stood = next((k for k, m in enumerate(self.observation.margins) if not math.isnan(m)),
                     len(bodies))
        up = bodies[stood:] or bodies
        heights = [b[1] for b in up]
        slips = [b[4] for b in up if not math.isnan(b[4])]
        return {
            "engine": self.config.physics,
            "height_min_m": round(min(heights), 6),
            "height_max_m": round(max(heights), 6),
            "height_mean_m": round(sum(heights) / len(heights), 6),
            "roll_max_deg": round(max(abs(math.degrees(b[2])) for b in up), 4),
            "pitch_max_deg": round(max(abs(math.degrees(b[3])) for b in up), 4),
            "slip_max_m_s": round(max(slips), 6) if slips else None,
            "slip_mean_m_s": round(sum(slips) / len(slips), 6) if slips else None,
            "feet_down_min": min(b[5] for b in up),
            "body_touched_floor": any(b[6] for b in bodies),
        }

    def summary(self) -> dict[str, object]:
        """The walk's figures, JSON-ready; same seed, same summary (wall time apart)."""
        bus, ms, g = self.bus, self.master, self.gait
        physics = self.body_figures()
        return {
            "gait": g.name,
            "seed": self.config.seed,
            "alpha_rad": self.config.alpha,
            "stance_speed_mm_s": self.config.stance_speed,
            "faults": str(self.config.faults),
            "sim_seconds": round(self.sim_seconds, 6),
            "handler_calls": g.calls,
            "steps": g.steps,
            "cycles": g.cycles,
            "turn_rad_s": self.config.turn,
            "distance_m": round(self.distance, 6),
            "displacement_m": [round(self.pose.x, 6), round(self.pose.y, 6)],
            "heading_deg": round(math.degrees(self.pose.heading), 4),
            "plant_distance_m": round(self.plant_distance(), 6),
            "plant_displacement_m": [round(self.plant_pose.x, 6), round(self.plant_pose.y, 6)],
            "plant_heading_deg": round(math.degrees(self.plant_pose.heading), 4),
            "min_stability_margin_m": _round(self.min_stability_margin),
            "legs_lost": [{"t": round(t, 4), "leg": name, "why": why}
                          for t, name, why in self.legs_lost],
            "joint_faults": [str(f) for f in self.config.joint_faults],
            "reply_margin_ms": round(self.reply_margin * 1000.0, 4),
            "give_up_s": self.give_up,
            "bus_utilisation": round(bus.utilisation, 6),
            "bus_bytes": bus.bytes_sent,
            "bus_frames": bus.frames,
            "collisions": bus.collisions,
            "collided_bytes": bus.collided_bytes,
            "transactions": ms.requests,
            "broadcasts": ms.broadcasts,
            "retries": ms.retries,
            "timeouts": ms.timeouts,
            "unreachable": ms.unreachable,
            "naks": ms.naks,
            "rtt_p50_ms": _ms(ms.rtt(50)),
            "rtt_p99_ms": _ms(ms.rtt(99)),
            "warnings_heard": self.warnings,
            "recoveries": self.recoveries,
            "stop_errors_resumed": len(g.faults),
            "errors_latched": [
                {"t": round(t, 4), "leg": name, "error": display(rec)}
                for t, name, rec in self.observation.errors
            ],
            "latched_at_end": [
                {"leg": name, "error": display(rec)} for name, rec in self.latched_at_end
            ],
            "failure": self.failure,
            **({} if physics is None else {"physics": physics}),
        }


def _round(x: float) -> float | None:
    return round(x, 6) if math.isfinite(x) else None


def _lengths(poses: list[tuple[float, float, float, float]]) -> list[tuple[float, float]]:
    out, total = [], 0.0
    for k, p in enumerate(poses):
        if k:
            total += math.dist(poses[k - 1][1:3], p[1:3])
        out.append((p[0], total))
    return out


def _ms(seconds: float) -> float | None:
    return None if math.isnan(seconds) else round(seconds * 1000.0, 4)


class RobotSim:
    """The batch walk of ``hexotica walk`` over a simulated robot (see the module docstring)."""

    def __init__(self, desc: RobotDescription, config: WalkConfig) -> None:
        if config.gait not in WALKING_GAITS:
            raise ValueError(f"unknown gait {config.gait!r}; one of {', '.join(WALKING_GAITS)}")
        self.desc = desc
        self.config = config
        self.robot: Robot | None = None
        self._t0 = 0.0

    @property
    def gait(self) -> GaitBase | None:
        """The gait walking (None before the robot is up)."""
        return None if self.robot is None else self.robot.gait_object

    @property
    def joints(self) -> list[list[JointPlant]]:
        """The simulated joints by leg, in the master's leg order (for fault injection)."""
        return [] if self.robot is None or self.robot.sim is None else self.robot.sim.joints

    @property
    def observation(self) -> Observation:
        if self.robot is None or self.robot.sim is None:
            return Observation()
        return self.robot.sim.observation

    @property
    def now(self) -> float:
        return asyncio.get_running_loop().time()

    @property
    def elapsed(self) -> float:
        """Loop seconds since the walk began (every time in the result counts from there)."""
        return self.now - self._t0

    async def run(
        self,
        progress: Callable[[RobotSim], None] | None = None,
        around: Callable[[Robot], contextlib.AbstractAsyncContextManager[object]] | None = None,
    ) -> WalkResult:
        """Walk for ``config.seconds`` of loop time; ``progress(self)`` is called at 10 Hz;
        ``around(robot)`` (e.g. a recording) is entered once the robot is up and left before
        it closes."""
        from hexotica.errors import HexoticaError
        from hexotica.node.robot import RobotFailed, build_simulated_robot, run_simulated

        cfg, desc = self.config, self.desc
        wall0 = time.perf_counter()
        loop = asyncio.get_running_loop()
        self._t0 = t0 = loop.time()
        failure: str | None = None
        latched: list[tuple[str, ErrorRecord]] = []
        robot = self.robot = build_simulated_robot(
            seed=cfg.seed, robot=desc, faults=cfg.faults, rate=cfg.handler_hz,
            observe_hz=cfg.observe_hz, gait=cfg.gait, margin=cfg.margin, give_up=cfg.give_up,
            physics=cfg.physics)
        sim = robot.sim
        assert sim is not None
        sim_end = t0
        ticker = FixedRateTask(lambda: progress(self) if progress else None, 10.0,
                               name="progress")
        ticking = ticker.start()
        for jf in cfg.joint_faults:
            if jf.leg not in sim.names:
                raise ValueError(f"no leg {jf.leg!r}; one of {', '.join(sim.names)}")
        injections: list[asyncio.TimerHandle] = []
        try:
            wrap = around or (lambda _robot: contextlib.nullcontext())
            async with run_simulated(robot), wrap(robot):
                t0 = robot.t0
                for jf in cfg.joint_faults:
                    joint = sim.joints[sim.names.index(jf.leg)][jf.joint]
                    injections.append(loop.call_at(t0 + jf.at, joint.inject, jf.fault))
                try:
                    if cfg.turn:
                        v = cfg.stance_speed / 1000.0
                        await robot.drive(v * math.cos(cfg.alpha), v * math.sin(cfg.alpha),
                                          cfg.turn)
                    else:
                        await robot.walk(cfg.gait, speed=cfg.speed, alpha=cfg.alpha)
                    await robot.wait(seconds=max(0.0, t0 + cfg.seconds - loop.time()))
                except RobotFailed:
                    failure = robot.failure_text
                sim_end = loop.time()
                gait = robot.gait_object
                if failure is None and robot.steps == 0:
                    # nothing went wrong that anyone reported, yet the robot did not walk
                    failure = (f"no step completed in {sim_end - t0:.2f} s (one {gait.name} "
                               f"phase takes about {gait.nominal_phase:.2f} s at this speed)")
                await robot.halt()  # no more moves: the legs are braked, then asked
                for leg, name in zip(robot.remote, robot.names, strict=True):
                    with contextlib.suppress(LegFault):
                        st = await leg.status()
                        if st.error.severity != Severity.NONE:
                            latched.append((name, st.error))
        except HexoticaError as exc:
            # a slave unreachable while the robot was set up fails the walk like one during
            # it: the caller still gets the summary and the picture
            failure = str(exc)
            sim_end = loop.time()
        finally:
            for handle in injections:
                handle.cancel()
            ticker.stop()
            ticking.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await ticking
        gait = robot.gait_object
        poses = robot.odometer.track(sim_end)
        obs = sim.observation
        keep = sum(1 for t in obs.t if t <= sim_end - t0 + 1e-9)
        del obs.t[keep:], obs.feet[keep:], obs.poses[keep:], obs.margins[keep:]
        del obs.bodies[keep:]
        obs.errors = [e for e in obs.errors if e[0] <= sim_end - t0 + 1e-9]
        # with physics, whether it fell is the physics' to say (the kinematic margin is only a
        # prediction), and a fall is the first thing to say about a walk
        fell = sim.tipped() if sim.physics is not None else None
        if fell is not None:
            failure = fell if failure is None or failure in fell else f"{fell}; {failure}"
        odo_end = poses[-1] if poses else (0.0, 0.0, 0.0, 0.0)
        feet_end = obs.poses[-1] if obs.poses else (0.0, 0.0, 0.0, 0.0)
        gap = math.dist(odo_end[1:3], feet_end[1:3])
        moved = max(math.hypot(*odo_end[1:3]), math.hypot(*feet_end[1:3]))
        if failure is None and gap > DISAGREE_M and gap > DISAGREE_SHARE * moved:
            # the master believes it walked somewhere the feet did not go: legs that report in
            # position without being there (a tolerance as wide as the stroke, say)
            failure = (f"odometry and the simulated feet disagree: the master counted "
                       f"({odo_end[1] * 100:+.1f}, {odo_end[2] * 100:+.1f}) cm, the feet "
                       f"carried the body ({feet_end[1] * 100:+.1f}, {feet_end[2] * 100:+.1f}) cm")
        tipped = [(t, m) for t, m in zip(obs.t, obs.margins, strict=True) if m < 0]
        if failure is None and tipped and sim.physics is None:
            t, m = min(tipped, key=lambda x: x[1])
            failure = (f"the body would have tipped over: static stability margin "
                       f"{m * 100:.1f} cm at {t:.2f} s ({len(tipped)} samples below 0)")
        gait.log.rebase(t0)
        gait.faults = [(t - t0, name, rec) for t, name, rec in gait.faults]
        return WalkResult(
            config=cfg,
            desc=desc,
            gait=gait,
            sim_seconds=sim_end - t0,
            wall_seconds=time.perf_counter() - wall0,
            bus=sim.bus.stats,
            master=robot.master.stats,
            observation=obs,
            warnings=sum(leg.warnings for leg in robot.remote),
            recoveries=sum(leg.recoveries for leg in robot.remote),
            latched_at_end=latched,
            failure=failure,
            poses=[(t - t0, x, y, h) for t, x, y, h in poses],
            reply_margin=robot.master.margin,
            legs_lost=list(robot.legs_lost),
            give_up=robot.master.give_up,
            executions={n.address: n.stats.executions for n in sim.nodes},
        )
