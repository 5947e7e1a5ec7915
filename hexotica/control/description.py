"""The robot description: one TOML file, loaded into frozen dataclasses and validated.

Theory of operation
-------------------
The packaged ``hexotica/data/robot.toml`` is the default; a user's file replaces it whole (no
merging, so what runs is what the file says). Loading checks every key against a schema: an
unknown key, a missing key, a wrong type or a value out of range raises
:class:`RobotDescriptionError` whose message names the key by its dotted path
(``slaves[1].legs[0].side``) and says what is allowed. The topology must name each of the six
(module, side) pairs exactly once, on slaves with distinct addresses 1..255.

The via points bound each other: no two closer than :data:`MIN_VIA_SPACING` (a zero stroke
would divide every speed ratio by zero), and ``leg.in_position_tolerance`` at most
:data:`TOLERANCE_FRACTION` of the shortest spacing, so that every move covers at least half of
its path (a tolerance of half the stroke made every leg "in position" at once: the gait ran
through its phases while no foot moved).

The file itself is bounded before it is parsed: at most :data:`MAX_FILE_BYTES` (``/dev/zero``
would be read until memory ran out), UTF-8 text (a byte-order mark is accepted), nested at most
as deep as the parser's recursion allows; each of these is the same one-line error naming the
file.

Hardware addressing is fixed by convention rather than by the file: a slave's local leg ``i`` is
on chip select ``i``; joint ``j`` (0 coxa, 1 femur, 2 tibia) is ADC device ``j`` and motor device
``j`` on that chip select.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from importlib import resources
from pathlib import Path
from typing import Any

from hexotica.control.kinematics import LegGeometry, inverse
from hexotica.control.validate import (
    RobotDescriptionError,
    array,
    enum_of,
    fail,
    integer,
    number,
    table,
)
from hexotica.proto.wire import DEFAULT_GIVE_UP, turnaround_s

__all__ = [
    "ControlParams",
    "LegId",
    "LegParams",
    "Module",
    "MonitorParams",
    "PhysicsParams",
    "PlantParams",
    "RobotDescription",
    "RobotDescriptionError",
    "Side",
    "SlaveSpec",
    "leg_ids_for",
    "load",
    "parse",
]

Vec3 = tuple[float, float, float]

#: the largest robot description file read (the packaged one is about 4 KB)
MAX_FILE_BYTES = 1 << 20
#: m: the closest two via points may be
MIN_VIA_SPACING = 1e-3
#: the in-position tolerance may be at most this fraction of the shortest via-point spacing
TOLERANCE_FRACTION = 0.25


class Module(Enum):
    """Where on the body a leg is (seed ``leg_struct.module``)."""

    FRONT = "FRONT"
    MID = "MID"
    REAR = "REAR"


class Side(Enum):
    """Which side of the body a leg is on (seed ``leg_struct.side``)."""

    RIGHT = "RIGHT"
    LEFT = "LEFT"


@dataclass(frozen=True, slots=True)
class LegId:
    module: Module
    side: Side


@dataclass(frozen=True, slots=True)
class SlaveSpec:
    address: int
    legs: tuple[LegId, ...]


@dataclass(frozen=True, slots=True)
class LegParams:
    geometry: LegGeometry
    joint_min: Vec3
    joint_max: Vec3
    via_points: tuple[Vec3, Vec3, Vec3, Vec3]
    in_position_tolerance: float
    max_joint_speed: float
    workspace_min: Vec3
    workspace_max: Vec3


@dataclass(frozen=True, slots=True)
class ControlParams:
    trajectory_hz: float
    pd_hz: float
    kp: float
    kd: float
    course_gain: float
    pot_filter: float
    #: the steering's acceleration limits: m/s^2 for the body's velocity, rad/s^2 for its turn
    #: rate (:mod:`hexotica.control.steer`)
    max_accel: float = 1.0
    max_angular_accel: float = 6.0


@dataclass(frozen=True, slots=True)
class MonitorParams:
    window: float
    command_threshold: float
    idle_threshold: float
    angle_change: float
    settle: float


@dataclass(frozen=True, slots=True)
class PlantParams:
    """The simulated joints' motor and pot (see :class:`hexotica.devices.JointParams`)."""

    dead_band: float
    saturation: float
    no_load_speed: float
    time_constant: float
    brake_time_constant: float
    pot_noise_counts: float
    runaway_duty: float
    hard_stop_margin: float


@dataclass(frozen=True, slots=True)
class PhysicsParams:
    """The rigid-body model a physics simulator needs (``[physics]``; the URDF's inertials,
    ``hexotica mjcf``, the MuJoCo joints of :mod:`hexotica.devices.physics`). SI units: kg,
    kg m^2, N m, m. A file without the table gets :data:`DEFAULT_PHYSICS` (it came later)."""

    #: the body (frame, boards, battery), kg; its centre of mass at the body frame's origin
    body_mass: float = 0.70
    #: the body's principal moments about x, y, z of the body frame, kg m^2 (default: a
    #: uniform 0.30 x 0.12 x 0.03 m box of 0.70 kg)
    body_inertia: Vec3 = (0.00089, 0.00530, 0.00609)
    #: per leg: coxa link (hip bracket and the femur motor), femur (and the tibia motor), tibia;
    #: kg, each a uniform rod along its member (its inertia follows from the geometry)
    link_mass: Vec3 = (0.040, 0.040, 0.020)
    #: a joint motor's torque at full duty and zero speed, through the gearing, N m; its
    #: torque falls linearly to 0 at ``plant.no_load_speed`` (back-EMF) and is clipped here
    stall_torque: float = 8.0
    #: the torque a braked joint holds before it slips, N m
    brake_torque: float = 8.0
    #: the foot: a sphere of this radius centred on the tibia's end point, m
    foot_radius: float = 0.008
    #: Coulomb friction of a foot on the floor (rubber on a hard floor: about 0.8)
    friction: float = 0.8


DEFAULT_PHYSICS = PhysicsParams()


@dataclass(frozen=True, slots=True)
class RobotDescription:
    """Everything the slaves (and later the master) need to know about the robot."""

    body_length: float
    body_width: float
    leg: LegParams
    control: ControlParams
    monitor: MonitorParams
    pot_k: Vec3
    pot_offset: Vec3
    motor_k: tuple[int, int, int]
    motor_offset: tuple[int, int, int]
    plant: PlantParams
    baud: int
    turnaround: float
    slaves: tuple[SlaveSpec, ...]
    source: str = "<packaged>"
    #: seconds a slave must have been silent before the master gives it up (``bus.give_up``;
    #: 0: after one request's attempts)
    give_up: float = DEFAULT_GIVE_UP
    #: masses, inertias, motor torque and contact (``[physics]``)
    physics: PhysicsParams = DEFAULT_PHYSICS

    def slave(self, address: int) -> SlaveSpec | None:
        """The topology entry for ``address``, or None."""
        return next((s for s in self.slaves if s.address == address), None)

    def turnaround_s(self, baud: int) -> float:
        """The slave's reply turnaround: the file's, or PROTOCOL.md's max(1 ms, 3.5 chars).

        ``baud`` is the rate the line actually runs at (``--baud`` overrides ``self.baud``):
        the character times are counted at that rate.
        """
        default = turnaround_s(baud)  # raises ValueError for a baud that is not positive
        return self.turnaround if self.turnaround > 0 else default


_POS = number(0.0, open_lo=True)
_VEC = array(3, number())
_LEG = {
    "coxa": number(0.0),
    "length_1": _POS,
    "length_2": _POS,
    "joint_min": _VEC,
    "joint_max": _VEC,
    "via_points": array(4, _VEC),
    "in_position_tolerance": _POS,
    "max_joint_speed": _POS,
    "workspace_min": _VEC,
    "workspace_max": _VEC,
}
_CONTROL = {
    "trajectory_hz": number(1.0, 10_000.0),
    "pd_hz": number(1.0, 100_000.0),
    "kp": number(0.0),
    "kd": number(0.0),
    "course_gain": number(0.0),
    "pot_filter": number(0.0),
    "max_accel": number(0.0, open_lo=True),
    "max_angular_accel": number(0.0, open_lo=True),
}
_MONITOR = {
    "window": _POS,
    "command_threshold": _POS,
    "idle_threshold": _POS,
    "angle_change": _POS,
    "settle": number(0.0),
}
_PLANT = {
    "dead_band": number(0.0, 0.5),
    "saturation": number(0.0, 1.0, open_lo=True),
    "no_load_speed": _POS,
    "time_constant": _POS,
    "brake_time_constant": _POS,
    "pot_noise_counts": number(0.0, 10.0),
    "runaway_duty": number(-1.0, 1.0),
    "hard_stop_margin": number(0.0),
}
# A zero pot k maps every count to one angle; a zero motor k (or an offset of 0 or 255, which
# leaves no words on one side of zero speed) gives a motor that cannot be driven.
_POTS = {"k": array(3, number(nonzero=True)), "offset": array(3, number())}
_MOTORS = {
    "k": array(3, integer(-255, 255, nonzero=True)),
    "offset": array(3, integer(1, 254)),
}
_PHYSICS = {
    "body_mass": _POS,
    "body_inertia": array(3, _POS),
    "link_mass": array(3, _POS),
    "stall_torque": _POS,
    "brake_torque": number(0.0),
    "foot_radius": number(0.0, 0.05, open_lo=True),
    "friction": number(0.0, 5.0, open_lo=True),
}
_BUS = {
    "baud": integer(300, 4_000_000),
    "turnaround": number(0.0, 1.0),
    "give_up": number(0.0, 60.0),
}
_LEG_ID = {"module": enum_of(Module), "side": enum_of(Side)}


def _slaves(v: Any, path: str) -> tuple[SlaveSpec, ...]:
    if not isinstance(v, list) or not v:
        raise fail(path, "an array of tables [[slaves]] with address and legs", v)
    out: list[SlaveSpec] = []
    seen: dict[tuple[Module, Side], str] = {}
    for i, s in enumerate(v):
        where = f"{path}[{i}]"
        t = table(s, where, {"address": integer(1, 255), "legs": lambda x, p: x})
        legs = t["legs"]
        if not isinstance(legs, list) or not 1 <= len(legs) <= 6:
            raise fail(f"{where}.legs", "an array of 1 to 6 {module, side} tables", legs)
        ids = []
        for j, leg in enumerate(legs):
            lt = table(leg, f"{where}.legs[{j}]", _LEG_ID)
            key = (lt["module"], lt["side"])
            if key in seen:
                raise RobotDescriptionError(
                    f"{where}.legs[{j}]: {key[0].value} {key[1].value} is already at {seen[key]};"
                    " each (module, side) must appear exactly once"
                )
            seen[key] = f"{where}.legs[{j}]"
            ids.append(LegId(*key))
        if any(o.address == t["address"] for o in out):
            raise RobotDescriptionError(f"{where}.address: {t['address']} is used twice")
        out.append(SlaveSpec(t["address"], tuple(ids)))
    missing = [f"{m.value} {s.value}" for m in Module for s in Side if (m, s) not in seen]
    if missing:
        raise RobotDescriptionError(f"{path}: no slave drives {', '.join(missing)}")
    return tuple(out)


def parse(doc: Mapping[str, Any], source: str = "<memory>") -> RobotDescription:
    """Validate a TOML document (as ``tomllib`` returns it) into a :class:`RobotDescription`."""
    try:
        top = table(
            {"physics": {}, **doc},
            "",
            {
                "body": lambda v, p: table(v, p, {"length": _POS, "width": _POS}),
                "leg": lambda v, p: table(v, p, _LEG),
                "control": lambda v, p: table(v, p, _CONTROL),
                "monitor": lambda v, p: table(v, p, _MONITOR),
                "pots": lambda v, p: table(v, p, _POTS),
                "motors": lambda v, p: table(v, p, _MOTORS),
                "plant": lambda v, p: table(v, p, _PLANT),
                # give_up came later: a file written before it walks with the default
                "bus": lambda v, p: table(
                    {"give_up": DEFAULT_GIVE_UP, **v} if isinstance(v, dict) else v, p, _BUS),
                "slaves": _slaves,
                # physics came later: a file without it (or a part of it) gets the defaults
                "physics": lambda v, p: table(
                    {**_physics_defaults(), **v} if isinstance(v, dict) else v, p, _PHYSICS),
            },
        )
    except RobotDescriptionError as exc:
        raise RobotDescriptionError(f"{source}: {exc}") from None
    leg = top["leg"]
    for j, name in enumerate(("coxa", "femur", "tibia")):
        if not leg["joint_min"][j] < leg["joint_max"][j]:
            raise RobotDescriptionError(
                f"{source}: leg.joint_min[{j}]: the {name} minimum must be below leg.joint_max[{j}]"
            )
        if not leg["workspace_min"][j] < leg["workspace_max"][j]:
            raise RobotDescriptionError(
                f"{source}: leg.workspace_min[{j}]: must be below leg.workspace_max[{j}]"
            )
    if not top["monitor"]["idle_threshold"] < top["monitor"]["command_threshold"]:
        raise RobotDescriptionError(
            f"{source}: monitor.idle_threshold: must be below monitor.command_threshold"
        )
    if not top["plant"]["dead_band"] < top["plant"]["saturation"]:
        raise RobotDescriptionError(f"{source}: plant.dead_band: must be below plant.saturation")
    a, b, c = top["physics"]["body_inertia"]
    if not (a + b >= c and b + c >= a and c + a >= b):
        # no rigid body has these moments (and MuJoCo refuses them)
        raise RobotDescriptionError(
            f"{source}: physics.body_inertia: principal moments must satisfy the triangle "
            f"inequality (each at most the sum of the other two), got {[a, b, c]}"
        )
    # The checks above should leave nothing for the geometry and the kinematics to refuse;
    # should one still raise ValueError, it becomes the one-line error naming the keys it came
    # from, never a traceback.
    try:
        geometry = LegGeometry(leg["length_1"], leg["length_2"], leg["coxa"])
    except ValueError as exc:
        raise RobotDescriptionError(
            f"{source}: leg.length_1, leg.length_2, leg.coxa: {exc}"
        ) from None
    try:
        lp = LegParams(
            geometry=geometry,
            **{k: v for k, v in leg.items() if k not in ("coxa", "length_1", "length_2")},
        )
        desc = RobotDescription(
            body_length=top["body"]["length"],
            body_width=top["body"]["width"],
            leg=lp,
            control=ControlParams(**top["control"]),
            monitor=MonitorParams(**top["monitor"]),
            pot_k=top["pots"]["k"],
            pot_offset=top["pots"]["offset"],
            motor_k=top["motors"]["k"],
            motor_offset=top["motors"]["offset"],
            plant=PlantParams(**top["plant"]),
            baud=top["bus"]["baud"],
            turnaround=top["bus"]["turnaround"],
            give_up=top["bus"]["give_up"],
            slaves=top["slaves"],
            source=source,
            physics=PhysicsParams(**top["physics"]),
        )
        _check_reachable(desc)
        _check_spacing(desc)
    except ValueError as exc:
        raise RobotDescriptionError(f"{source}: leg.via_points: {exc}") from None
    return desc


def _physics_defaults() -> dict[str, Any]:
    d = DEFAULT_PHYSICS
    return {f.name: (list(v) if isinstance(v := getattr(d, f.name), tuple) else v)
            for f in dataclasses.fields(PhysicsParams)}


def _check_reachable(desc: RobotDescription) -> None:
    limits = list(zip(desc.leg.joint_min, desc.leg.joint_max, strict=True))
    for i, p in enumerate(desc.leg.via_points):
        res = inverse(desc.leg.geometry, p, limits)
        if not res.reachable:
            raise RobotDescriptionError(
                f"{desc.source}: leg.via_points[{i}]: not reachable by the leg ({res.reason})"
            )
        inside = all(
            lo <= c <= hi
            for c, lo, hi in zip(p, desc.leg.workspace_min, desc.leg.workspace_max, strict=True)
        )
        if not inside:
            raise RobotDescriptionError(
                f"{desc.source}: leg.via_points[{i}]: outside leg.workspace_min..workspace_max"
            )


def _check_spacing(desc: RobotDescription) -> None:
    points = desc.leg.via_points
    pairs = [(i, j) for i in range(len(points)) for j in range(i + 1, len(points))]
    dist = {(i, j): math.dist(points[i], points[j]) for i, j in pairs}
    (i, j), closest = min(dist.items(), key=lambda item: item[1])
    if not closest >= MIN_VIA_SPACING:
        raise RobotDescriptionError(
            f"{desc.source}: leg.via_points[{j}]: {closest * 1e3:g} mm from leg.via_points[{i}]; "
            f"via points must be at least {MIN_VIA_SPACING * 1e3:g} mm apart (a step needs a "
            "stroke, a lift and a swing)"
        )
    tol = desc.leg.in_position_tolerance
    if not tol <= TOLERANCE_FRACTION * closest:
        raise RobotDescriptionError(
            f"{desc.source}: leg.in_position_tolerance: expected at most "
            f"{TOLERANCE_FRACTION * closest:.4g} m ({TOLERANCE_FRACTION:g} of the {closest:.4g} m "
            f"between leg.via_points[{i}] and [{j}]), got {tol:g}; a larger tolerance is in "
            "position before the foot has moved"
        )


def _read(path: str | Path) -> bytes:
    """The file's bytes, at most :data:`MAX_FILE_BYTES` (a device such as /dev/zero never ends)."""
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise RobotDescriptionError(f"cannot read {path}: {exc.strerror or exc}") from None
    if len(data) > MAX_FILE_BYTES:
        raise RobotDescriptionError(
            f"{path}: larger than {MAX_FILE_BYTES >> 20} MiB; not a robot description"
        )
    return data


def _decode(data: bytes, source: str) -> str:
    """UTF-8 text, with or without a byte-order mark; the first bad byte is named."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise RobotDescriptionError(
            f"{source}: not UTF-8 text: byte 0x{data[exc.start]:02x} at line {line} "
            "(save the file as UTF-8)"
        ) from None


def load(path: str | Path | None = None) -> RobotDescription:
    """Load and validate a robot description file; ``None`` loads the packaged default."""
    if path is None:
        data = resources.files("hexotica").joinpath("data/robot.toml").read_bytes()
        source = "robot.toml (packaged)"
    else:
        source = str(path)
        data = _read(path)
    text = _decode(data, source)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RobotDescriptionError(f"{source}: not valid TOML: {exc}") from None
    except RecursionError:
        raise RobotDescriptionError(
            f"{source}: not valid TOML: arrays or tables nested too deeply"
        ) from None
    return parse(doc, source)


def leg_ids_for(desc: RobotDescription, address: int, count: int | None = None) -> list[LegId]:
    """The identities of the legs a slave at ``address`` drives.

    From the topology entry for ``address``; ``count`` (the ``--legs`` option) overrides how
    many. Local legs beyond the entry's are RIGHT at even and LEFT at odd numbers, on the
    entry's first module (MID when the address is not in the topology).
    """
    spec: Sequence[LegId] = () if (s := desc.slave(address)) is None else s.legs
    n = len(spec) if count is None else count
    if n < 1:
        raise RobotDescriptionError(
            f"{desc.source}: slaves: address {address} drives no legs; pass --legs K (1..6)"
        )
    module = spec[0].module if spec else Module.MID
    return [
        spec[i] if i < len(spec) else LegId(module, Side.RIGHT if i % 2 == 0 else Side.LEFT)
        for i in range(n)
    ]
