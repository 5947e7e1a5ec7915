"""Simulated hardware for a slave, built from the robot description.

Each local leg ``i`` gets three :class:`~hexotica.devices.SimJoint` s on chip select ``i``
(ADC and motor device ``j`` for joint ``j``, as :mod:`hexotica.control.description` fixes), with the
description's plant, pot and motor parameters, the hard stops ``hard_stop_margin`` outside the
joint ranges, and the joints starting at the posture that puts the foot at the via points'
centre (a leg standing in its neutral stance). Noise comes from one seeded ``random.Random``
per joint, derived from ``seed``, the slave's address, the leg and the joint
(:func:`hexotica.devices.seeds.stream`), so runs replay exactly and no two joints of the robot
draw the same noise.
"""

from __future__ import annotations

from collections.abc import Callable

from hexotica.control.description import RobotDescription
from hexotica.control.kinematics import inverse
from hexotica.devices import JointParams, SimBackend, SimJoint, seeds
from hexotica.runtime import virtual_clock_of


def joint_params(desc: RobotDescription, joint: int, initial_angle: float) -> JointParams:
    """The :class:`JointParams` of joint ``joint`` (0 coxa, 1 femur, 2 tibia)."""
    pl = desc.plant
    offset = desc.motor_offset[joint]
    return JointParams(
        zero_word=offset,
        full_scale_words=min(offset, 255 - offset),
        dead_band=pl.dead_band,
        saturation=pl.saturation,
        no_load_speed=pl.no_load_speed,
        time_constant=pl.time_constant,
        brake_time_constant=pl.brake_time_constant,
        min_angle=desc.leg.joint_min[joint] - pl.hard_stop_margin,
        max_angle=desc.leg.joint_max[joint] + pl.hard_stop_margin,
        pot_k=desc.pot_k[joint],
        pot_offset=desc.pot_offset[joint],
        pot_noise_counts=pl.pot_noise_counts,
        runaway_duty=pl.runaway_duty,
        initial_angle=initial_angle,
    )


def neutral_posture(desc: RobotDescription) -> tuple[float, float, float]:
    """Joint angles that put the foot at the centre of the via points."""
    vias = desc.leg.via_points
    centre = tuple(sum(p[i] for p in vias) / len(vias) for i in range(3))
    res = inverse(desc.leg.geometry, centre)
    return (float(res.q[0]), float(res.q[1]), float(res.q[2]))


def simulated_backend(
    desc: RobotDescription, legs: int, clock: Callable[[], float], seed: int = 0,
    address: int = 0,
) -> tuple[SimBackend, list[list[SimJoint]]]:
    """A :class:`SimBackend` with ``legs`` legs of three joints, for the slave at bus
    ``address``; also the joints, by leg."""
    backend = SimBackend()
    # a virtual loop's clock, handed to the joints to read as a field (None on a real clock)
    fast = virtual_clock_of(clock)
    q = neutral_posture(desc)
    joints: list[list[SimJoint]] = []
    for i in range(legs):
        row = []
        for j in range(3):
            joint = SimJoint(
                joint_params(desc, j, q[j]), seeds.stream(seed, "pot", address, i, j), clock,
                fast
            )
            backend.add_joint(i, j, j, joint)
            row.append(joint)
        joints.append(row)
    return backend, joints
