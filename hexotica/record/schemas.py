"""The recordings' message types: ROS 2 ``.msg`` definitions and the topic table.

Theory of operation
-------------------
A recording is MCAP with the ``ros2`` profile: every channel's schema is a ``ros2msg``
definition, concatenated with the definitions it uses the way rosbag2 writes them (the main
type, then ``====`` lines and ``MSG: pkg/Type`` sections), and every message is CDR. So any
MCAP reader with a ROS 2 decoder (Foxglove, PlotJuggler, ``mcap-ros2-support``, ``ros2 bag``)
decodes every topic from the file alone, without this package.

Standard ROS 2 types carry whatever has one (joint states, poses, the velocity command, tf);
the rest are ``hexotica_msgs/msg/*`` types whose ``.msg`` files ship in
``hexotica/record/msg/`` (copy them into a ROS package of that name to have ``ros2 bag play``
publish those topics too). The standard definitions below are the upstream ones without their
comments and constants (the wire form is the same).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache
from importlib import resources

#: standard ROS 2 definitions used here, by short name
STANDARD = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/String": "string data",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\nPose pose",
    "geometry_msgs/PoseArray": "std_msgs/Header header\nPose[] poses",
    "geometry_msgs/Twist": "Vector3 linear\nVector3 angular",
    "geometry_msgs/TwistStamped": "std_msgs/Header header\nTwist twist",
    "geometry_msgs/Transform": "Vector3 translation\nQuaternion rotation",
    "geometry_msgs/TransformStamped":
        "std_msgs/Header header\nstring child_frame_id\nTransform transform",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "sensor_msgs/JointState": "std_msgs/Header header\nstring[] name\nfloat64[] position\n"
                              "float64[] velocity\nfloat64[] effort",
}
OURS = "hexotica_msgs"
_PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
})


@cache
def _ours() -> dict[str, str]:
    folder = resources.files("hexotica.record").joinpath("msg")
    return {f"{OURS}/{p.name.removesuffix('.msg')}": p.read_text("utf-8").strip()
            for p in folder.iterdir() if p.name.endswith(".msg")}


def text(short: str) -> str:
    """The definition of one type (``pkg/Type``), without those it uses."""
    found = STANDARD.get(short) or _ours().get(short)
    if found is None:
        raise KeyError(f"no message definition for {short}")
    return found


def _uses(short: str) -> list[str]:
    """The complex types that ``short``'s fields name, as short names, in order of use."""
    package = short.split("/")[0]
    out: list[str] = []
    for line in text(short).splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        kind = re.sub(r"\[.*\]$", "", line.split()[0])
        if kind in _PRIMITIVES:
            continue
        out.append(kind if "/" in kind else f"{package}/{kind}")
    return out


def dependencies(short: str) -> list[str]:
    """Every type ``short`` (``pkg/Type``) uses, directly or not, each once, breadth first."""
    seen = [short]
    todo = list(_uses(short))
    while todo:
        dep = todo.pop(0)
        if dep not in seen:
            seen.append(dep)
            todo.extend(_uses(dep))
    return seen[1:]


@cache
def definition(name: str) -> str:
    """The concatenated ``ros2msg`` definition of ``name`` (``pkg/msg/Type``), with every
    type it uses, each once."""
    package, _, kind = name.split("/")
    short = f"{package}/{kind}"
    parts = [text(short)]
    parts += [f"{'=' * 80}\nMSG: {dep}\n{text(dep)}" for dep in dependencies(short)]
    return "\n".join(parts) + "\n"


@dataclass(frozen=True, slots=True)
class Topic:
    """One channel of a recording."""

    name: str
    type: str  # pkg/msg/Type
    what: str  # one line, for docs/recording.md
    sim_only: bool = False
    #: written once at the start and offered transient local (latched), as ROS 2 publishes
    #: ``/tf_static`` and ``/robot_description``: a subscriber that comes later still gets it
    latched: bool = False

    @property
    def qos(self) -> str:
        """The channel's ``offered_qos_profiles`` metadata, as rosbag2 writes it (see
        :func:`offered_qos_profiles`)."""
        return offered_qos_profiles(latched=self.latched)


#: rmw's enum values (rmw/types.h): KEEP_LAST, RELIABLE, TRANSIENT_LOCAL / VOLATILE, AUTOMATIC
_KEEP_LAST, _RELIABLE, _TRANSIENT_LOCAL, _VOLATILE, _AUTOMATIC = 1, 1, 1, 2, 1
#: RMW_DURATION_INFINITE as rosbag2 writes it (sec, nsec)
_INFINITE = (9223372036, 854775807)


@cache
def offered_qos_profiles(*, latched: bool) -> str:
    """One publisher's QoS as the YAML text rosbag2 puts in an MCAP channel's
    ``offered_qos_profiles`` metadata (and in metadata.yaml up to its version 8, the format
    Humble writes and every later rosbag2 still reads: the policies as rmw's integers).

    Reliable, keep last; transient local (depth 1) for a ``latched`` topic, else volatile
    (depth 10); deadline, lifespan and the liveliness lease infinite, liveliness automatic.
    ``ros2 bag play`` offers each topic with the profile recorded for it, so tf2's static
    listener and a RobotModel started after the play began still get the latched ones."""
    sec, nsec = _INFINITE
    forever = f"\n    sec: {sec}\n    nsec: {nsec}"
    return (f"- history: {_KEEP_LAST}\n  depth: {1 if latched else 10}\n"
            f"  reliability: {_RELIABLE}\n"
            f"  durability: {_TRANSIENT_LOCAL if latched else _VOLATILE}\n"
            f"  deadline:{forever}\n  lifespan:{forever}\n  liveliness: {_AUTOMATIC}\n"
            f"  liveliness_lease_duration:{forever}\n"
            "  avoid_ros_namespace_conventions: false")


#: every topic a recording may hold (docs/recording.md is this table)
TOPICS = (
    Topic("/robot_description", "std_msgs/msg/String", "the URDF (hexotica urdf), once at start",
          latched=True),
    Topic("/tf", "tf2_msgs/msg/TFMessage",
          "odom -> base_link from the odometry; in simulation every leg link at the measured"
          " joint angles"),
    Topic("/tf_static", "tf2_msgs/msg/TFMessage", "the feet's fixed joints, once at start",
          latched=True),
    Topic("/joint_states", "sensor_msgs/msg/JointState",
          "18 joints: measured angle (rad) and velocity (rad/s)", sim_only=True),
    Topic("/joint_commands", "sensor_msgs/msg/JointState",
          "18 joints: commanded (reference) angle (rad)", sim_only=True),
    Topic("/hexotica/motor_words", f"{OURS}/msg/MotorWords",
          "18 joints: the last motor command word (0..255)", sim_only=True),
    Topic("/hexotica/pose/odometry", "geometry_msgs/msg/PoseStamped",
          "the body pose from the stance strokes commanded (frame odom)"),
    Topic("/hexotica/pose/truth", "geometry_msgs/msg/PoseStamped",
          "the true body pose (frame odom)", sim_only=True),
    Topic("/hexotica/pose/body", "geometry_msgs/msg/PoseStamped",
          "the standing body posed over the nominal stance (Robot.pose_body: x, y, yaw), while"
          " a pose holds (frame base_link)"),
    Topic("/hexotica/feet/commanded", "geometry_msgs/msg/PoseArray",
          "the via point each leg was last sent, leg order (frame base_link)"),
    Topic("/hexotica/feet/true", "geometry_msgs/msg/PoseArray",
          "the true feet, leg order (frame base_link)", sim_only=True),
    Topic("/cmd_vel", "geometry_msgs/msg/TwistStamped",
          "the velocity command vx, vy (m/s), wz (rad/s) (frame base_link)"),
    Topic("/hexotica/twist/measured", "geometry_msgs/msg/TwistStamped",
          "the body's twist measured from the odometry over the last 0.5 s, as /cmd_vel; NaN"
          " until measured"),
    Topic("/hexotica/twist/truth", "geometry_msgs/msg/TwistStamped",
          "the true body twist, from the true pose over the last 0.5 s, as /cmd_vel",
          sim_only=True),
    Topic("/hexotica/state", f"{OURS}/msg/GaitState",
          "gait, walking, speed, steps, cycles, task lateness"),
    Topic("/hexotica/legs", f"{OURS}/msg/LegStates",
          "each leg: via point, phase, in position, alpha, speed, last error, enabled"),
    Topic("/hexotica/errors", f"{OURS}/msg/LegError", "a leg's latched error, when it changes"),
    Topic("/hexotica/bus", f"{OURS}/msg/BusFigures", "the master's transaction counters"),
    Topic("/hexotica/sim", f"{OURS}/msg/SimTruth",
          "feet on the ground, stability margin; with --physics the body's height, roll, pitch,"
          " each stance foot's slip, the body on the floor", sim_only=True),
    Topic("/hexotica/transactions", f"{OURS}/msg/BusTransaction",
          "every bus transaction: request, reply or timeout, attempts, NAK, round trip"),
)
TOPIC = {t.name: t for t in TOPICS}
