"""What the robot reports about itself: poses, commands, snapshots, bus transactions.

Every type here is a frozen value, in the public frames of ROS REP 103 (the body frame of
:mod:`hexotica.control.body`: x forward, y left, z up; angles counter-clockwise; metres,
radians, seconds). Times count from the robot's start, on its loop's clock (virtual time in a
simulation). :func:`as_dict` turns any of them into plain JSON-ready data (for the live view,
recordings and ``--json``).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from typing import Any

from hexotica.control.body import Pose as Pose  # re-exported: the body frame is their home
from hexotica.control.body import Twist as Twist
from hexotica.control.posing import BodyPose as BodyPose
from hexotica.proto import ErrorRecord, Message

Vec3 = tuple[float, float, float]


class LegPhase(enum.Enum):
    """What a leg is doing, as the master's gait knows it."""

    #: not yet placed by a gait
    IDLE = "idle"
    #: on the ground (pushing, or standing at touch-down or lift-off)
    STANCE = "stance"
    #: in the air
    SWING = "swing"
    #: taken out of service (a FATAL error, or ``Robot.disable_leg``), held clear of the ground
    LIFTED = "lifted"


@dataclass(frozen=True, slots=True)
class LegSnapshot:
    """One leg as the master sees it."""

    name: str  # "FRONT RIGHT"
    slave: int
    leg: int  # local leg number on its slave
    via: int | None  # the via point last sent
    phase: LegPhase
    in_position: bool  # reported being at ``via``
    alpha: float  # direction of travel last sent (rad)
    speed: int  # foot speed of the last move (mm/s)
    error: ErrorRecord  # the last error it reported (NONE if none)
    enabled: bool = True


@dataclass(frozen=True, slots=True)
class JointSample:
    """One simulated joint: reference and measured angle (rad), measured velocity (rad/s), the
    last motor command word (0..255)."""

    name: str  # "FRONT RIGHT coxa"
    commanded: float
    measured: float
    velocity: float
    motor_word: int


@dataclass(frozen=True, slots=True)
class BodyTruth:
    """What a physics simulation knows of the body (``--physics mujoco``): its pose in the
    frame it started in (x forward, y left, m; z its origin's height above the floor), roll and
    pitch (rad), and per foot in leg order whether it touches the floor and how fast it slides
    on it (m/s, horizontal; NaN for a foot in the air)."""

    pose: Pose
    height: float
    roll: float
    pitch: float
    contacts: tuple[bool, ...]
    slip: tuple[float, ...]
    #: the body itself (not a foot or a leg) touches the floor
    body_on_floor: bool = False


@dataclass(frozen=True, slots=True)
class SimTruth:
    """What only a simulation knows: where the feet and the body really are."""

    pose: Pose  # the body, from the simulated feet (with physics: the physical body's)
    feet: tuple[Vec3, ...]  # true foot positions, body frame, in leg order
    on_ground: tuple[bool, ...]
    joints: tuple[JointSample, ...]  # 3 per leg, in leg order: coxa, femur, tibia
    stability_margin: float  # m; negative: the body would have tipped over
    body: BodyTruth | None = None  # physics only


@dataclass(frozen=True, slots=True)
class BusFigures:
    """The master's transaction counters so far."""

    requests: int = 0
    replies: int = 0
    retries: int = 0
    timeouts: int = 0
    naks: int = 0
    unreachable: int = 0
    broadcasts: int = 0
    rtt_p50_ms: float | None = None
    rtt_p99_ms: float | None = None


@dataclass(frozen=True, slots=True)
class Snapshot:
    """The robot at one instant (``Robot.telemetry()`` yields one per gait tick)."""

    t: float
    gait: str
    walking: bool
    command: Twist
    speed: float  # the gait's stance speed scale (mm/s)
    steps: int
    cycles: int
    pose: Pose  # odometry
    legs: tuple[LegSnapshot, ...]
    hips: tuple[Vec3, ...]  # body frame, leg order
    feet_commanded: tuple[Vec3, ...]  # the via point each leg was last sent, body frame
    bus: BusFigures
    lateness_p99_ms: float | None = None  # the gait handler's wake-up lateness
    sim: SimTruth | None = None
    #: the body over the nominal stance while a pose holds (``Robot.body_pose``), else None
    body_pose: BodyPose | None = None


@dataclass(frozen=True, slots=True)
class Transaction:
    """One bus transaction as the master saw it (:meth:`BusMaster.add_listener
    <hexotica.node.bus_master.BusMaster.add_listener>`): when it was asked for (s), the
    request, the reply (None: no answer), how many copies were written, the round trip (s,
    first write to reply; nan without one), and the wait before the first write (s: the line
    or the slave busy with another transaction; nan if nothing was written; not recorded)."""

    t: float
    addr: int
    request: Message
    reply: Message | None
    attempts: int
    rtt: float
    wait: float = math.nan


def as_dict(value: Any) -> Any:
    """Plain data (dicts, lists, numbers, strings, None) for any telemetry value: dataclasses
    become dicts by field, enums their value, messages ``{"type": name, ...fields}``; non-finite
    floats become None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, enum.Enum):
        return value.value if not isinstance(value, int) else int(value)
    if isinstance(value, ErrorRecord):
        return {"severity": value.severity.name, "num": int(value.num), "leg": int(value.leg),
                "angle": int(value.angle), "new": bool(value.new)}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out = {f.name: as_dict(getattr(value, f.name)) for f in dataclasses.fields(value)
               if not f.name.startswith("_")}
        if isinstance(value, Message):
            out = {"type": type(value).__name__, **out}
        return out
    if isinstance(value, list | tuple):
        return [as_dict(v) for v in value]
    if isinstance(value, dict):
        return {str(k): as_dict(v) for k, v in value.items()}
    return value
