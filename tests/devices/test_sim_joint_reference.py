"""The fast joint plant computes exactly what the old one did (ReferenceJoint), bit for bit."""

import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hexotica.devices import Adc, JointFault, JointParams, Motor, SimBackend, SimJoint
from hexotica.devices.sim_joint_reference import ReferenceBackend, ReferenceJoint

FAULTS = [JointFault.BLOCKED, JointFault.POT_DISCONNECTED, JointFault.DEAD_MOTOR,
          JointFault.RUNAWAY, JointFault.BLOCKED | JointFault.RUNAWAY]

op = st.one_of(
    st.tuples(st.just("wait"), st.sampled_from([0.0, 1e-4, 5e-4, 1e-3, 0.0137, 0.4, 2.0])),
    st.tuples(st.just("word"), st.integers(0, 255)),
    st.tuples(st.just("speed"), st.floats(-20.0, 20.0)),
    st.tuples(st.just("brake"), st.booleans()),
    st.tuples(st.just("inject"), st.sampled_from(range(len(FAULTS)))),
    st.tuples(st.just("clear"), st.sampled_from([-1, *range(len(FAULTS))])),
    st.tuples(st.just("set_angle"), st.floats(-2.0, 2.0)),
)


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def observe(joint: SimJoint | ReferenceJoint) -> tuple[float, float, int, int, bool]:
    return (joint.angle, joint.velocity, joint.pot_count(), joint.word, joint.braked)


def random_ops(rng: random.Random, n: int) -> list[tuple[str, object]]:
    """A long seeded mix, mostly commands and waits (as a walk gives), faults now and then."""
    ops: list[tuple[str, object]] = []
    for _ in range(n):
        r = rng.random()
        if r < 0.35:
            ops.append(("wait", rng.choice([1e-3, 1e-3, 5e-4, 0.0137, 0.4])))
        elif r < 0.6:
            ops.append(("word", rng.randrange(256)))
        elif r < 0.8:
            ops.append(("speed", rng.uniform(-8.0, 8.0)))
        elif r < 0.87:
            ops.append(("brake", rng.random() < 0.5))
        elif r < 0.92:
            ops.append(("inject", rng.randrange(len(FAULTS))))
        elif r < 0.97:
            ops.append(("clear", rng.randrange(-1, len(FAULTS))))
        else:
            ops.append(("set_angle", rng.uniform(-2.0, 2.0)))
    return ops


@pytest.mark.parametrize("seed", range(5))
def test_a_long_seeded_run_matches_the_reference_bit_for_bit(seed: int) -> None:
    rng = random.Random(seed)
    check_against_reference(random_ops(rng, 3000), seed, rng.uniform(-1.5, 1.5))


@given(ops=st.lists(op, min_size=10, max_size=80), seed=st.integers(0, 2**16),
       start=st.floats(-1.5, 1.5))
def test_fast_plant_matches_the_reference_bit_for_bit(
    ops: list[tuple[str, object]], seed: int, start: float
) -> None:
    check_against_reference(ops, seed, start)


def check_against_reference(ops: list[tuple[str, object]], seed: int, start: float) -> None:
    params = JointParams(initial_angle=start, pot_noise_counts=0.7)
    clock = Clock()
    fast = SimJoint(params, random.Random(seed), clock)
    ref = ReferenceJoint(params, random.Random(seed), clock)
    fb, rb = SimBackend(), ReferenceBackend()
    fb.add_joint(0, 0, 1, fast)
    rb.add_joint(0, 0, 1, ref)
    f_motor, r_motor = Motor(fb, 0, 1, 29, 128), Motor(rb, 0, 1, 29, 128)
    f_adc, r_adc = Adc(fb, 0, 0, params.pot_k, params.pot_offset), Adc(
        rb, 0, 0, params.pot_k, params.pot_offset)
    for kind, arg in ops:
        if kind == "wait":
            assert isinstance(arg, float)
            clock.t += arg
        elif kind == "word":
            assert isinstance(arg, int)
            fast.command(arg)
            ref.command(arg)
        elif kind == "speed":
            assert isinstance(arg, float)
            assert f_motor.set_speed(arg) == r_motor.set_speed(arg)
        elif kind == "brake":
            assert isinstance(arg, bool)
            fast.set_brake(arg)
            ref.set_brake(arg)
        elif kind == "inject":
            assert isinstance(arg, int)
            fast.inject(FAULTS[arg])
            ref.inject(FAULTS[arg])
        elif kind == "clear":
            assert isinstance(arg, int)
            fault = None if arg < 0 else FAULTS[arg]
            fast.clear(fault)
            ref.clear(fault)
        else:
            assert isinstance(arg, float)
            fast.set_angle(arg)
            ref.set_angle(arg)
        assert f_adc.read_value() == r_adc.read_value()  # the noise streams stay in step
        assert observe(fast) == observe(ref)
        assert fast.faults == ref.faults


def test_motor_and_adc_go_straight_to_the_simulated_joint() -> None:
    clock = Clock()
    joint = SimJoint(JointParams(pot_noise_counts=0.0), random.Random(1), clock)
    backend = SimBackend()
    backend.add_joint(2, 0, 1, joint)
    assert backend.adc_joint(2, 0) is joint
    assert backend.motor_joint(2, 1) is joint
    assert backend.adc_joint(2, 1) is None
    assert backend.motor_joint(3, 1) is None
    motor = Motor(backend, 2, 1, 29, 128)
    motor.set_speed(1.0)
    assert joint.word == 157
    assert Adc(backend, 2, 0, 0.0125, -1.6).read_count() == joint.pot_count()
