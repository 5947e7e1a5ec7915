"""Names shared by the URDF, the recordings and their reader: joints, links and frames.

One home for the mapping between the project's names (``LegId``, ``"FRONT RIGHT"``,
:class:`~hexotica.node.telemetry.JointSample` names such as ``"FRONT RIGHT coxa"``) and the
ROS-style names a URDF and a ``sensor_msgs/JointState`` use (``"front_right_coxa"``), so that a
viewer given both moves the right joint.
"""

from __future__ import annotations

from functools import cache

from hexotica.control.description import LegId, Module, Side

#: the three joints of a leg, from the body out
JOINTS = ("coxa", "femur", "tibia")
#: the body frame (REP 103) and the frame the odometry is expressed in
BASE_FRAME = "base_link"
ODOM_FRAME = "odom"


def leg_name(ident: LegId) -> str:
    """``"FRONT RIGHT"``: how the master and telemetry name a leg."""
    return f"{ident.module.value} {ident.side.value}"


def leg_prefix(ident: LegId) -> str:
    """``"front_right"``: the prefix of the leg's links and joints in the URDF."""
    return f"{ident.module.value.lower()}_{ident.side.value.lower()}"


def joint_name(ident: LegId, joint: int) -> str:
    """``"front_right_coxa"``: joint ``joint`` (0 coxa, 1 femur, 2 tibia) of leg ``ident``."""
    return f"{leg_prefix(ident)}_{JOINTS[joint]}"


@cache
def ros_joint_name(sample_name: str) -> str:
    """The URDF joint name for a :class:`JointSample` name (``"FRONT RIGHT coxa"``)."""
    return sample_name.lower().replace(" ", "_")


def sample_name(ros_name: str) -> str:
    """The :class:`JointSample` name for a URDF joint name (inverse of :func:`ros_joint_name`)."""
    module, side, joint = ros_name.split("_")
    return f"{module.upper()} {side.upper()} {joint}"


def leg_id(name: str) -> LegId:
    """The ``LegId`` of ``"FRONT RIGHT"``; raises ValueError for another string."""
    module, _, side = name.partition(" ")
    return LegId(Module(module), Side(side))
