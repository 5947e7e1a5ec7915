r"""A URDF of the robot description, so RViz, Foxglove or any URDF viewer can draw the robot.

Theory of operation
-------------------
The URDF's root link is ``base_link``, the body frame of REP 103
(:mod:`hexotica.control.body`): x forward, y left, z up, origin at the body's centre. Each leg
is a chain of three revolute joints and a fixed foot::

    base_link --{leg}_coxa--> {leg}_coxa_link --{leg}_femur--> {leg}_femur_link
              --{leg}_tibia--> {leg}_tibia_link --{leg}_foot_joint (fixed)--> {leg}_foot

with ``{leg}`` = ``front_right`` ... ``rear_left`` (:mod:`hexotica.record.names`), the joint
names the recordings' ``sensor_msgs/JointState`` use. Every joint's angle is exactly the
project's angle (:mod:`hexotica.control.kinematics`: ``q0`` coxa, ``q1`` femur elevation,
``q2`` tibia from the femur line), so the description's joint limits apply unchanged.

URDF frames are right-handed, the leg frames of a left leg are not (x outward, y forward, z
up). So each coxa joint sits at its hip with its x axis outward:

- a right leg: yaw -pi/2 (x outward = body -y; its y is then body +x, the leg frame itself),
  coxa axis +z;
- a left leg: yaw +pi/2 (x outward = body +y; its y is body -x, the mirror of the leg frame's
  y), coxa axis **-z**, so that a positive ``q0`` swings the foot forward on both sides, as it
  does in the leg frames.

After the coxa the chain lies in the leg's vertical plane, x along the leg and z up on both
sides; femur and tibia turn about -y (a positive angle lifts, as ``q1`` does). The femur
joint is ``coxa`` out along x, the tibia ``length_1`` further, the foot ``length_2`` beyond.

Every link has the ``<inertial>`` and ``<collision>`` of the robot's rigid-body model
(:mod:`hexotica.control.mjcf`, the same numbers as ``hexotica mjcf``: the description's
``[physics]`` masses, the body box, the members as cylinders, the feet as spheres), and every
joint's ``<limit>`` the motor's stall torque as its effort, so that pybullet or Gazebo can
simulate it.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

from hexotica.control.body import hip
from hexotica.control.description import LegId, Module, RobotDescription, Side
from hexotica.control.kinematics import Vec3
from hexotica.control.mjcf import (
    BODY_HEIGHT,
    MEMBER,
    Inertial,
    body_inertial,
    foot_inertial,
    link_inertial,
)
from hexotica.record.names import BASE_FRAME, JOINTS, joint_name, leg_prefix

_LEG_ORDER = tuple(LegId(m, s) for m in Module for s in Side)


def _num(v: float) -> str:
    return repr(float(v)) if v != 0 else "0"


def _vec(*v: float) -> str:
    return " ".join(_num(x) for x in v)


def _origin(parent: ET.Element, xyz: tuple[float, float, float],
            rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, "origin", xyz=_vec(*xyz), rpy=_vec(*rpy))


def _link(robot: ET.Element, name: str, geometry: tuple[str, dict[str, str]],
          at: tuple[float, float, float], material: str, inertial: Inertial,
          collision: tuple[tuple[str, dict[str, str]], tuple[float, float, float],
                           tuple[float, float, float]] | None) -> None:
    link = ET.SubElement(robot, "link", name=name)
    visual = ET.SubElement(link, "visual")
    _origin(visual, at)
    ET.SubElement(ET.SubElement(visual, "geometry"), geometry[0], geometry[1])
    ET.SubElement(visual, "material", name=material)
    if collision is not None:
        (shape, attrs), xyz, rpy = collision
        element = ET.SubElement(link, "collision")
        _origin(element, xyz, rpy)
        ET.SubElement(ET.SubElement(element, "geometry"), shape, attrs)
    element = ET.SubElement(link, "inertial")
    _origin(element, inertial.com)
    ET.SubElement(element, "mass", value=_num(inertial.mass))
    ixx, iyy, izz = inertial.moments
    ET.SubElement(element, "inertia", ixx=_num(ixx), ixy="0", ixz="0", iyy=_num(iyy), iyz="0",
                  izz=_num(izz))


def _joint(robot: ET.Element, name: str, kind: str, parent: str, child: str,
           xyz: tuple[float, float, float], rpy: tuple[float, float, float] = (0.0, 0.0, 0.0),
           axis: tuple[float, float, float] | None = None,
           limit: tuple[float, float, float] | None = None, effort: float = 0.0) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type=kind)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    _origin(joint, xyz, rpy)
    if axis is not None:
        ET.SubElement(joint, "axis", xyz=_vec(*axis))
    if limit is not None:
        lo, hi, velocity = limit
        ET.SubElement(joint, "limit", lower=_num(lo), upper=_num(hi), effort=_num(effort),
                      velocity=_num(velocity))


@dataclass(frozen=True, slots=True)
class Joint:
    """One joint of the URDF: its child link sits at ``xyz`` in its parent's frame, turned by
    ``yaw`` about z, then by the joint angle about ``axis`` (None: a fixed joint)."""

    name: str
    parent: str
    child: str
    xyz: Vec3
    yaw: float = 0.0
    axis: Vec3 | None = None
    limit: tuple[float, float, float] | None = None  # lower, upper (rad), velocity (rad/s)

    def transform(self, q: float = 0.0) -> tuple[Vec3, tuple[float, float, float, float]]:
        """The child's frame in the parent's at joint angle ``q``: translation and rotation
        (quaternion x, y, z, w)."""
        sy, cy = math.sin(0.5 * self.yaw), math.cos(0.5 * self.yaw)
        if self.axis is None:
            return self.xyz, (0.0, 0.0, sy, cy)
        ax, ay, az = self.axis
        s, c = math.sin(0.5 * q), math.cos(0.5 * q)
        # (0, 0, sy, cy) * (ax s, ay s, az s, c)
        return self.xyz, (cy * ax * s - sy * ay * s, cy * ay * s + sy * ax * s,
                          cy * az * s + sy * c, cy * c - sy * az * s)


def chain(desc: RobotDescription) -> tuple[Joint, ...]:
    """Every joint of the URDF of ``desc``, four per leg (coxa, femur, tibia, the fixed foot),
    legs in (module, side) order; see the module docstring."""
    g = desc.leg.geometry
    lo, hi, speed = desc.leg.joint_min, desc.leg.joint_max, desc.leg.max_joint_speed
    out: list[Joint] = []
    for ident in _LEG_ORDER:
        p = leg_prefix(ident)
        left = ident.side is Side.LEFT
        links = [f"{p}_{j}_link" for j in JOINTS]
        out += [
            Joint(joint_name(ident, 0), BASE_FRAME, links[0], hip(desc, ident),
                  0.5 * math.pi if left else -0.5 * math.pi, (0.0, 0.0, -1.0 if left else 1.0),
                  (lo[0], hi[0], speed)),
            Joint(joint_name(ident, 1), links[0], links[1], (g.coxa, 0.0, 0.0),
                  axis=(0.0, -1.0, 0.0), limit=(lo[1], hi[1], speed)),
            Joint(joint_name(ident, 2), links[1], links[2], (g.length_1, 0.0, 0.0),
                  axis=(0.0, -1.0, 0.0), limit=(lo[2], hi[2], speed)),
            Joint(f"{p}_foot_joint", links[2], f"{p}_foot", (g.length_2, 0.0, 0.0)),
        ]
    return tuple(out)


def urdf(desc: RobotDescription, name: str = "hexotica") -> str:
    """The URDF (XML text) of robot description ``desc``; see the module docstring."""
    robot = ET.Element("robot", name=name)
    robot.append(ET.Comment(f" generated by hexotica urdf from {desc.source} "))
    for material, rgba in (("body", "0.25 0.3 0.4 1"), ("leg", "0.85 0.55 0.15 1"),
                           ("foot", "0.1 0.1 0.1 1")):
        ET.SubElement(ET.SubElement(robot, "material", name=material), "color", rgba=rgba)
    box = ("box", {"size": _vec(desc.body_length, desc.body_width, BODY_HEIGHT)})
    _link(robot, BASE_FRAME, box, (0.0, 0.0, 0.0), "body", body_inertial(desc),
          (box, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    g = desc.leg.geometry
    # a member as a cylinder along the link's x axis (a URDF cylinder lies along z)
    along_x = (0.0, 0.5 * math.pi, 0.0)
    for ident in _LEG_ORDER:
        p = leg_prefix(ident)
        links = [f"{p}_{j}_link" for j in JOINTS]
        for k, (link, length) in enumerate(zip(links, (g.coxa, g.length_1, g.length_2),
                                               strict=True)):
            # the coxa link: the horizontal offset to the femur axis (a stub on the hip if
            # none, drawn but not solid)
            drawn = max(length, MEMBER)
            rod = ("cylinder", {"radius": _num(0.5 * MEMBER), "length": _num(length)})
            _link(robot, link, ("box", {"size": _vec(drawn, MEMBER, MEMBER)}),
                  (0.5 * length, 0.0, 0.0), "leg", link_inertial(desc, k),
                  (rod, (0.5 * length, 0.0, 0.0), along_x) if length > 0 else None)
        foot = ("sphere", {"radius": _num(desc.physics.foot_radius)})
        _link(robot, f"{p}_foot", foot, (0.0, 0.0, 0.0), "foot", foot_inertial(desc),
              (foot, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    for j in chain(desc):
        _joint(robot, j.name, "fixed" if j.axis is None else "revolute", j.parent, j.child,
               j.xyz, (0.0, 0.0, j.yaw), j.axis, j.limit, desc.physics.stall_torque)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
