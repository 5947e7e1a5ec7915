import math
import random

import pytest

from hexotica.devices import DeviceError, JointFault, JointParams, SimJoint
from hexotica.devices.adc import count_for
from hexotica.devices.physics import PhysicsBackend, PhysicsJoint, PhysicsWorld

pytest.importorskip("mujoco", reason="the physics extra (mujoco) is not installed")

STALL = 8.0
PARAMS = JointParams(no_load_speed=4.0, time_constant=0.02, pot_noise_counts=0.0)


def _model(*, gravity: bool, mass: float = 0.0) -> str:
    """One hinge about y with a DC-motor actuator as control/mjcf.py writes it; with gravity, a
    point mass 0.1 m out along x loads it."""
    arm = PARAMS.time_constant * STALL / PARAMS.no_load_speed
    load = (f'<inertial pos="0.1 0 0" mass="{mass}" diaginertia="1e-6 1e-6 1e-6"/>'
            if mass else '<inertial pos="0 0 0" mass="1e-3" diaginertia="1e-9 1e-9 1e-9"/>')
    return f"""<mujoco><compiler angle="radian" autolimits="true"/>
      <option timestep="0.001" integrator="implicitfast"
        gravity="0 0 {-9.81 if gravity else 0}"/>
      <worldbody><geom name="floor" type="plane" size="1 1 0.1" pos="0 0 -1"/>
        <body name="arm"><joint name="j" type="hinge" axis="0 -1 0" armature="{arm}"
          range="-1.6 1.6" solreffriction="0.002 1" solimpfriction="0.999 0.9999 0.001"/>
          {load}<geom name="body" type="sphere" size="0.001" contype="0" conaffinity="0"/>
        </body></worldbody>
      <actuator><general name="j" joint="j" ctrlrange="-1 1" gainprm="{STALL}"
        biastype="affine" biasprm="0 0 {-STALL / PARAMS.no_load_speed}"
        forcerange="{-STALL} {STALL}"/></actuator></mujoco>"""


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _joint(xml: str, params: JointParams = PARAMS,
           brake: float = STALL) -> tuple[Clock, PhysicsWorld, PhysicsJoint]:
    clock = Clock()
    world = PhysicsWorld(xml, clock)
    return clock, world, world.joint("j", "j", params, random.Random(1), brake)


def test_an_unloaded_hinge_follows_the_kinematic_joints_speed_and_lag() -> None:
    clock, _, joint = _joint(_model(gravity=False))
    kinematic = SimJoint(PARAMS, random.Random(1), clock)
    for j in (joint, kinematic):
        j.set_brake(False)
        j.command(128 + 64)  # half duty
    for t in (0.01, 0.02, 0.05, 0.2):
        clock.t = t
        # the same velocity lag (1 ms of step apart) and the same steady speed
        assert joint.velocity == pytest.approx(kinematic.velocity, rel=0.05, abs=0.02), t
    assert joint.velocity == pytest.approx(PARAMS.steady_speed(64 / 127), rel=0.01)
    assert joint.angle == pytest.approx(kinematic.angle, rel=0.03)


def test_the_world_steps_once_per_millisecond_of_the_clock() -> None:
    clock, world, joint = _joint(_model(gravity=False))
    joint.pot_count()
    assert world.steps == 0
    clock.t = 0.0109
    joint.pot_count()
    joint.command(200)
    assert world.steps == 10
    clock.t = 0.011
    assert joint.angle > 0.0
    assert world.steps == 11


def test_the_pot_reads_the_hinge_angle_through_the_adc_conversion() -> None:
    _, _, joint = _joint(_model(gravity=False))
    joint.set_angle(0.4321)
    assert joint.pot_count() == count_for(0.4321, PARAMS.pot_k, PARAMS.pot_offset)
    joint.inject(JointFault.POT_DISCONNECTED)
    assert joint.pot_count() == 0


def test_a_brake_holds_a_load_below_its_torque_and_slips_above_it() -> None:
    xml = _model(gravity=True, mass=2.0)  # 1.96 N m about the hinge
    for brake, holds in ((STALL, True), (1.0, False)):
        clock, _, joint = _joint(xml, brake=brake)
        joint.set_brake(True)
        clock.t = 1.0
        assert (abs(joint.angle) < 1e-3) is holds, brake


def test_a_motor_holds_a_load_below_its_stall_torque() -> None:
    clock, _, joint = _joint(_model(gravity=True, mass=2.0))
    joint.command(128 + 127)  # full duty up: 8 N m against 1.96
    clock.t = 0.2
    assert joint.velocity > 0.5 * PARAMS.no_load_speed


def test_faults_block_kill_and_run_away_the_motor() -> None:
    clock, _, joint = _joint(_model(gravity=False))
    joint.inject(JointFault.BLOCKED)
    joint.command(255)
    clock.t = 0.2
    assert abs(joint.angle) < 1e-3
    joint.clear()
    joint.inject(JointFault.DEAD_MOTOR)
    clock.t = 0.4
    assert abs(joint.velocity) < 1e-3
    joint.clear()
    joint.inject(JointFault.RUNAWAY)
    joint.command(128)
    clock.t = 0.6
    assert joint.velocity == pytest.approx(PARAMS.steady_speed(PARAMS.runaway_duty), rel=0.02)
    assert joint.faults == JointFault.RUNAWAY


def test_the_backend_routes_addresses_and_refuses_unwired_ones() -> None:
    clock, world, joint = _joint(_model(gravity=False))
    backend = PhysicsBackend()
    backend.add_joint(0, 1, 2, joint)
    with pytest.raises(DeviceError, match="already wired"):
        backend.add_joint(0, 1, 3, joint)
    backend.motor_brake(0, 2, False)
    backend.motor_write(0, 2, 255)
    clock.t = 0.1
    assert backend.adc_read(0, 1) > count_for(0.0, PARAMS.pot_k, PARAMS.pot_offset)
    with pytest.raises(DeviceError, match="no ADC at cs 1 device 1"):
        backend.adc_read(1, 1)
    with pytest.raises(DeviceError, match=r"not 0\.\.255"):
        backend.motor_write(0, 2, 256)
    with pytest.raises(DeviceError, match="no joint 'nope'"):
        world.joint("nope", "j", PARAMS, random.Random(0), 0.0)
    assert math.isfinite(joint.angle)


def test_a_world_that_diverges_stops_there_and_says_so() -> None:
    clock, world, joint = _joint(_model(gravity=False))
    clock.t = 0.005
    joint.pot_count()
    before = world.diverged
    assert before is None
    world.data.qvel[0] = math.nan  # what a blown-up simulation looks like to MuJoCo
    clock.t = 0.010
    joint.pot_count()
    assert world.diverged is not None
    assert "diverged at 0.006 s" in world.diverged
    steps = world.steps
    clock.t = 0.5
    joint.command(255)
    assert world.steps == steps  # no step after the divergence: MuJoCo reset the state


def test_on_the_real_clock_the_world_keeps_up_with_the_loops_time() -> None:
    import asyncio

    async def main() -> None:
        loop = asyncio.get_running_loop()
        world = PhysicsWorld(_model(gravity=False), loop.time)
        joint = world.joint("j", "j", PARAMS, random.Random(1), STALL)
        await asyncio.sleep(0.03)
        before = loop.time()
        joint.pot_count()
        after = loop.time()

        def due(t: float) -> int:
            return int((t - world.t0) / world.dt + 1e-6)

        assert due(before) <= world.steps <= due(after)
        assert world.steps >= 30

    asyncio.run(main())
