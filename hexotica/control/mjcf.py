r"""The robot as a rigid-body model: link inertials, collision shapes, and its MJCF for MuJoCo.

Theory of operation
-------------------
One model, written twice: :func:`mjcf` for MuJoCo (``hexotica mjcf``, the joints of
``--physics mujoco``) and the URDF's ``<inertial>`` and ``<collision>`` elements
(:mod:`hexotica.record.urdf`) for pybullet and Gazebo. Both come from the robot description:
the geometry of ``[body]`` and ``[leg]``, the masses, motor and contact of ``[physics]``
(:class:`~hexotica.control.description.PhysicsParams`), the plant of ``[plant]``. The chain and
its frames are the URDF's (see :mod:`hexotica.record.urdf`; the names are the same)::

    world --floor (plane, z = 0)
          --base_link (free joint: the body, a box) --{leg}_coxa (hinge, +z right / -z left)
              --{leg}_coxa_link --{leg}_femur (hinge, -y) --{leg}_femur_link
              --{leg}_tibia (hinge, -y) --{leg}_tibia_link --(welded) {leg}_foot (sphere)

Every joint angle is the project's (:mod:`hexotica.control.kinematics`), so a foot's forward
kinematics in MuJoCo is ours (tests/control/test_mjcf.py checks it in MuJoCo and in pybullet).

Masses: the body's ``body_mass`` at its centre with the principal moments ``body_inertia``;
each link ``link_mass`` as a uniform rod of its member (square section :data:`MEMBER`), its
centre of mass half way along; a foot :data:`FOOT_MASS`. Only the floor touches the robot (its
own parts never collide with each other): the body box, the members as capsules and the feet as
spheres of ``foot_radius``, with ``friction`` (MuJoCo takes the larger of the two geoms').

The motor of each hinge is a MuJoCo ``general`` actuator whose control is the drive fraction
-1..1 that the command word gives (dead band and saturation applied, as the kinematic plant):
``torque = stall_torque * u - (stall_torque / no_load_speed) * qdot`` (a DC motor through its
gearing: the back-EMF term makes the unloaded speed ``u * no_load_speed``), clipped to
``stall_torque``. The hinge's ``armature`` is the gearing's reflected rotor inertia,
``time_constant * stall_torque / no_load_speed``: an unloaded joint then has the kinematic
plant's velocity lag ``time_constant``. The hard stops are the joint range widened by
``plant.hard_stop_margin``. One step is :data:`TIMESTEP` (1 ms), implicit-fast integration.

The keyframe ``stand`` is the start of a walk: every leg at the posture that puts its foot at
the via points' centre, the body at the height that puts the feet on the floor.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

from hexotica.control.body import hip
from hexotica.control.description import LegId, Module, RobotDescription, Side
from hexotica.control.simulated import neutral_posture

#: the physics step, s: one per millisecond of the loop's time
TIMESTEP = 0.001
#: thickness of the body box, and the side of a leg member's square section (m)
BODY_HEIGHT = 0.03
MEMBER = 0.012
#: a foot's own mass (kg): a token, so that a URDF simulator finds one on every link
FOOT_MASS = 0.001
#: the free body's joint, the floor, the keyframe that starts a walk
ROOT_JOINT = "root"
FLOOR = "floor"
BODY_GEOM = "body"
STAND_KEY = "stand"
#: MuJoCo's rolling and torsional friction of a foot (only the sliding one is ours)
_TORSION, _ROLLING = 0.005, 0.0001
#: the brake's dry friction as a stiff constraint (MuJoCo's default lets a braked joint creep
#: at a few hundredths of a rad/s under the body's weight; this, at a few 1e-5)
_FRICTION_REF, _FRICTION_IMP = "0.002 1", "0.999 0.9999 0.001"
JOINTS = ("coxa", "femur", "tibia")
LEG_ORDER = tuple(LegId(m, s) for m in Module for s in Side)


@dataclass(frozen=True, slots=True)
class Inertial:
    """A link's mass (kg), centre of mass (m, link frame) and principal moments about it
    (kg m^2, along the link frame's axes)."""

    mass: float
    com: tuple[float, float, float]
    moments: tuple[float, float, float]


def prefix(ident: LegId) -> str:
    """``"front_right"``: the prefix of a leg's links and joints (the URDF's)."""
    return f"{ident.module.value.lower()}_{ident.side.value.lower()}"


def joint_name(ident: LegId, joint: int) -> str:
    """``"front_right_coxa"``: a hinge, its actuator and its URDF joint."""
    return f"{prefix(ident)}_{JOINTS[joint]}"


def foot_name(ident: LegId) -> str:
    return f"{prefix(ident)}_foot"


def member_lengths(desc: RobotDescription) -> tuple[float, float, float]:
    """The length of the coxa, femur and tibia members (m)."""
    g = desc.leg.geometry
    return (g.coxa, g.length_1, g.length_2)


def body_inertial(desc: RobotDescription) -> Inertial:
    ph = desc.physics
    return Inertial(ph.body_mass, (0.0, 0.0, 0.0), ph.body_inertia)


def link_inertial(desc: RobotDescription, joint: int) -> Inertial:
    """Link ``joint`` (0 coxa, 1 femur, 2 tibia) as a uniform rod along its x axis."""
    m = desc.physics.link_mass[joint]
    length = member_lengths(desc)[joint]
    side = m * MEMBER ** 2 / 12.0
    return Inertial(m, (0.5 * length, 0.0, 0.0),
                    (2.0 * side, side + m * length ** 2 / 12.0, side + m * length ** 2 / 12.0))


def foot_inertial(desc: RobotDescription) -> Inertial:
    r = desc.physics.foot_radius
    i = 0.4 * FOOT_MASS * r * r
    return Inertial(FOOT_MASS, (0.0, 0.0, 0.0), (i, i, i))


def total_mass(desc: RobotDescription) -> float:
    """The whole robot, kg."""
    return desc.physics.body_mass + 6 * (sum(desc.physics.link_mass) + FOOT_MASS)


def stand_height(desc: RobotDescription) -> float:
    """The body's height (m, its origin above the floor) at the neutral posture, feet down."""
    q = neutral_posture(desc)
    g = desc.leg.geometry
    z = g.length_1 * math.sin(q[1]) + g.length_2 * math.sin(q[1] + q[2])
    return -z + desc.physics.foot_radius


def nominal_height(desc: RobotDescription) -> float:
    """The body's height (m) with the feet on the floor at the stance via points' z."""
    return -desc.leg.via_points[0][2] + desc.physics.foot_radius


def armature(desc: RobotDescription) -> float:
    """The reflected rotor inertia at a joint (kg m^2) that gives the plant's velocity lag."""
    pl = desc.plant
    return pl.time_constant * desc.physics.stall_torque / pl.no_load_speed


def _num(v: float) -> str:
    return repr(float(v)) if v != 0 else "0"


def _vec(*v: float) -> str:
    return " ".join(_num(x) for x in v)


def _inertial(parent: ET.Element, inertial: Inertial) -> None:
    ET.SubElement(parent, "inertial", pos=_vec(*inertial.com), mass=_num(inertial.mass),
                  diaginertia=_vec(*inertial.moments))


def mjcf(desc: RobotDescription, name: str = "hexotica") -> str:
    """The MJCF (XML text) of robot description ``desc``; see the module docstring."""
    ph, pl = desc.physics, desc.plant
    friction = _vec(ph.friction, _TORSION, _ROLLING)
    root = ET.Element("mujoco", model=name)
    root.append(ET.Comment(f" generated by hexotica mjcf from {desc.source} "))
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep=_num(TIMESTEP), integrator="implicitfast")
    default = ET.SubElement(root, "default")
    # the robot's geoms touch the floor only (contype 2 & conaffinity 1: never each other)
    ET.SubElement(default, "geom", contype="2", conaffinity="1", friction=friction,
                  density="0")
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", name="sun", pos="0 0 3", dir="0 0 -1", directional="true")
    ET.SubElement(world, "geom", name=FLOOR, type="plane", size="5 5 0.1", contype="1",
                  conaffinity="1", friction=friction, rgba="0.8 0.8 0.8 1")
    base = ET.SubElement(world, "body", name="base_link", pos=_vec(0, 0, stand_height(desc)))
    ET.SubElement(base, "freejoint", name=ROOT_JOINT)
    _inertial(base, body_inertial(desc))
    ET.SubElement(base, "geom", name=BODY_GEOM, type="box", rgba="0.25 0.3 0.4 1",
                  size=_vec(0.5 * desc.body_length, 0.5 * desc.body_width, 0.5 * BODY_HEIGHT))
    lo, hi, margin = desc.leg.joint_min, desc.leg.joint_max, pl.hard_stop_margin
    lengths = member_lengths(desc)
    arm = armature(desc)
    actuators = ET.SubElement(root, "actuator")
    for ident in LEG_ORDER:
        left = ident.side is Side.LEFT
        yaw = 0.5 * math.pi if left else -0.5 * math.pi
        parent = base
        pos: tuple[float, float, float] = hip(desc, ident)
        quat: tuple[float, ...] = (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))
        for j in range(3):
            axis = (0.0, 0.0, -1.0 if left else 1.0) if j == 0 else (0.0, -1.0, 0.0)
            link = ET.SubElement(parent, "body", name=f"{joint_name(ident, j)}_link",
                                 pos=_vec(*pos), quat=_vec(*quat))
            ET.SubElement(link, "joint", name=joint_name(ident, j), type="hinge",
                          axis=_vec(*axis), range=_vec(lo[j] - margin, hi[j] + margin),
                          armature=_num(arm), solreffriction=_FRICTION_REF,
                          solimpfriction=_FRICTION_IMP)
            _inertial(link, link_inertial(desc, j))
            if lengths[j] > 0:
                ET.SubElement(link, "geom", type="capsule", size=_num(0.5 * MEMBER),
                              fromto=_vec(0, 0, 0, lengths[j], 0, 0), rgba="0.85 0.55 0.15 1")
            ET.SubElement(actuators, "general", name=joint_name(ident, j),
                          joint=joint_name(ident, j), ctrlrange="-1 1",
                          gainprm=_num(ph.stall_torque), biastype="affine",
                          biasprm=_vec(0, 0, -ph.stall_torque / pl.no_load_speed),
                          forcerange=_vec(-ph.stall_torque, ph.stall_torque))
            parent, pos, quat = link, (lengths[j], 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)
        foot = ET.SubElement(parent, "body", name=foot_name(ident), pos=_vec(*pos))
        _inertial(foot, foot_inertial(desc))
        ET.SubElement(foot, "geom", name=foot_name(ident), type="sphere",
                      size=_num(ph.foot_radius), rgba="0.1 0.1 0.1 1")
        ET.SubElement(foot, "site", name=foot_name(ident), size="0.002")
    q = neutral_posture(desc)
    qpos = [0.0, 0.0, stand_height(desc), 1.0, 0.0, 0.0, 0.0, *(q * len(LEG_ORDER))]
    ET.SubElement(ET.SubElement(root, "keyframe"), "key", name=STAND_KEY, qpos=_vec(*qpos))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"
