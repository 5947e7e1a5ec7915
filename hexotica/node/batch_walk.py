"""The batch walk of ``hexotica walk``: walk a simulated robot for a while, then check the walk.

Theory of operation
-------------------
:class:`RobotSim` builds a simulated robot (:mod:`hexotica.node.simulated`), walks (or drives,
with ``turn``) for ``seconds`` through the Robot's public calls, injects the joint faults it was
given at their times, then halts the robot (its last instant is what it was), asks every leg
its status (the master's view of what is latched) and leaves, which QUITs the slaves. A
failure of the robot (a phase that timed out, a leg fault, a slave given up) ends the walk
early; it is kept in :attr:`WalkResult.failure`. The end-of-walk checks fail a walk that did
not take a step, whose odometry and simulated feet disagree grossly, or whose body would have
tipped over (the static margin below zero).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from hexotica.control import body
from hexotica.control.body import Pose
from hexotica.control.description import RobotDescription
from hexotica.control.gait import GaitBase
from hexotica.control.gaits import GAITS, WALKING_GAITS
from hexotica.control.latch import display
from hexotica.control.odometry import path_length
from hexotica.devices import BusFaults, BusStats, JointFault
from hexotica.devices.plant import JointPlant
from hexotica.errors import HexoticaError
from hexotica.node.bus_master import MasterStats
from hexotica.node.modes import RobotFailed
from hexotica.node.reporting import ms as _ms
from hexotica.node.robot import Robot
from hexotica.node.simulated import SIM_MARGIN, build_simulated_robot, run_simulated
from hexotica.node.simulation import JOINTS, Observation
from hexotica.proto import ErrorRecord, Message
from hexotica.proto.wire import DEFAULT_GIVE_UP
from hexotica.runtime import FixedRateTask

#: the stance (body) speed each gait walks at unless told otherwise, mm/s
DEFAULT_SPEED = {name: GAITS[name].default_speed for name in WALKING_GAITS}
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
    #: over every gait the robot walked (a stop and another gait between), not ``gait``'s only
    steps: int
    cycles: int
    handler_calls: int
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
            "handler_calls": self.handler_calls,
            "steps": self.steps,
            "cycles": self.cycles,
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
                latched = await robot.latched()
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
        poses = robot.track(sim_end)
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
            warnings=robot.warnings_heard,
            recoveries=robot.recoveries,
            latched_at_end=latched,
            steps=robot.steps,
            cycles=robot.cycles,
            handler_calls=robot.calls,
            failure=failure,
            poses=[(t - t0, x, y, h) for t, x, y, h in poses],
            reply_margin=robot.master.margin,
            legs_lost=list(robot.legs_lost),
            give_up=robot.master.give_up,
            executions={n.address: n.stats.executions for n in sim.nodes},
        )
