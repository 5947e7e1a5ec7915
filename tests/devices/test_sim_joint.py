import math
import random

import pytest

from hexotica.devices import Adc, JointFault, JointParams, Motor, SimBackend, SimJoint


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def make(params: JointParams | None = None, seed: int = 1) -> tuple[SimJoint, Motor, Adc, Clock]:
    p = params or JointParams()
    clock = Clock()
    joint = SimJoint(p, random.Random(seed), clock)
    backend = SimBackend()
    backend.add_joint(0, 0, 1, joint)
    return joint, Motor(backend, 0, 1, 21, 128), Adc(backend, 0, 0, p.pot_k, p.pot_offset), clock


def test_step_response_is_first_order_with_the_time_constant() -> None:
    joint, motor, _, clock = make()
    p = joint.params
    motor.set_speed(3.0)
    v_final = p.steady_speed((motor.last.word - 128) / 127)
    clock.t = p.time_constant
    assert joint.velocity == pytest.approx(v_final * (1 - math.exp(-1)), rel=1e-9)
    clock.t = 10 * p.time_constant
    assert joint.velocity == pytest.approx(v_final, rel=1e-4)
    # angle = integral of v: v_final * (t - tau * (1 - e^(-t/tau)))
    t = clock.t
    expected = v_final * (t - p.time_constant * (1 - math.exp(-t / p.time_constant)))
    assert joint.angle == pytest.approx(expected, rel=1e-9)


def test_result_does_not_depend_on_how_often_the_joint_is_read() -> None:
    a, ma, _, ca = make()
    b, mb, _, cb = make()
    ma.set_speed(4.0)
    mb.set_speed(4.0)
    for i in range(1, 301):
        ca.t = i * 0.00037
        a.advance()
    cb.t = ca.t
    assert b.angle == pytest.approx(a.angle, rel=1e-9)
    assert b.velocity == pytest.approx(a.velocity, rel=1e-9)


def test_dead_band_holds_still_and_saturation_caps_speed() -> None:
    joint, motor, _, clock = make()
    motor.set_speed(0.25)  # word 133: duty 0.039 < 5 %
    clock.t = 1.0
    assert joint.angle == 0.0
    joint.set_angle(-1.5)
    motor.set_speed(6.0)  # duty 0.992 > saturation
    clock.t = 1.2
    assert joint.velocity == pytest.approx(joint.params.no_load_speed, rel=1e-3)


def test_hard_stops_clamp_the_angle_and_kill_the_velocity() -> None:
    joint, motor, _, clock = make()
    motor.set_speed(6.0)
    clock.t = 2.0
    assert joint.angle == joint.params.max_angle
    assert joint.velocity == 0.0
    motor.set_speed(-6.0)
    clock.t = 4.0
    assert joint.angle == joint.params.min_angle


def test_brake_stops_faster_than_coasting() -> None:
    coast, mc, _, cc = make()
    brake, mb, _, cb = make()
    for m in (mc, mb):
        m.set_speed(5.0)
    cc.t = cb.t = 0.2
    mc.set_speed(0.0)
    mb.stop()
    cc.t = cb.t = 0.21
    assert abs(brake.velocity) < abs(coast.velocity) / 5
    assert brake.braked


def test_pot_reads_through_the_adc_quantised_and_noisy_but_seeded() -> None:
    p = JointParams(initial_angle=0.5, pot_noise_counts=1.0)
    _, _, adc, _ = make(p, seed=7)
    counts = [adc.read_count() for _ in range(2000)]
    exact = (0.5 - p.pot_offset) / p.pot_k
    mean = sum(counts) / len(counts)
    assert abs(mean - exact) < 0.1
    assert len(set(counts)) > 3  # noise spreads over several counts
    assert abs(adc.read_smooth(2000) - 0.5) < 0.1 * p.pot_k + p.pot_k / 2
    _, _, adc2, _ = make(p, seed=7)
    assert [adc2.read_count() for _ in range(2000)] == counts
    _, _, adc3, _ = make(JointParams(initial_angle=0.5, pot_noise_counts=0.0))
    assert adc3.read_count() == round(exact)


def test_faults_blocked_pot_dead_motor_runaway() -> None:
    joint, motor, adc, clock = make()
    joint.inject(JointFault.BLOCKED)
    motor.set_speed(4.0)
    clock.t = 0.5
    assert joint.angle == 0.0
    joint.clear(JointFault.BLOCKED)
    clock.t = 0.6
    assert joint.angle > 0.1

    joint.inject(JointFault.POT_DISCONNECTED | JointFault.DEAD_MOTOR)
    assert adc.read_count() == 0
    before = joint.angle
    clock.t = 2.0  # the dead motor coasts to rest
    assert joint.velocity == 0.0
    assert joint.angle > before
    motor.set_speed(-4.0)
    clock.t = 2.5
    assert joint.velocity == 0.0
    joint.clear()
    assert adc.read_count() > 0

    motor.stop()
    joint.inject(JointFault.RUNAWAY)
    start = joint.angle
    clock.t = 2.7
    assert joint.angle > start + 0.3
    assert joint.velocity == pytest.approx(joint.params.steady_speed(0.5), rel=1e-2)


def test_a_reversal_integrates_the_same_in_one_jump_as_in_many_small_reads() -> None:
    a, ma, _, ca = make()
    b, mb, _, cb = make()
    for m in (ma, mb):
        m.set_speed(5.0)
    ca.t = cb.t = 0.1
    ma.set_speed(-5.0)
    mb.set_speed(-5.0)
    for i in range(1, 1001):
        ca.t = 0.1 + i * 0.0001
        a.advance()
    cb.t = ca.t
    assert b.angle == pytest.approx(a.angle, rel=1e-9)
    assert b.velocity == pytest.approx(a.velocity, rel=1e-9)
    assert a.velocity < 0


@pytest.mark.parametrize("raw", [0.5, 1.5, 2.5, 127.5, 128.5, 254.5, 2.4999999999999996])
def test_the_pot_counts_inline_rounding_is_round_on_ties_too(raw: float) -> None:
    # pot_count spells adc.round_half_even out (the 1 kHz path); ties go to even, as round()
    p = JointParams(pot_k=1.0, pot_offset=0.0, pot_noise_counts=0.0, min_angle=-1e3,
                    max_angle=1e3, initial_angle=raw)
    joint = SimJoint(p, random.Random(0), Clock())
    assert joint.pot_count() == round(raw)
