import math
import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hexotica.devices import Adc, Motor, MotorCommand, SimBackend
from hexotica.devices.backend import DeviceError


class RecordingBackend:
    """A card that returns a fixed count and records what it is told."""

    def __init__(self, count: int = 0) -> None:
        self.count = count
        self.words: list[int] = []
        self.brakes: list[bool] = []
        self.resets = 0

    def adc_read(self, cs: int, device: int) -> int:
        return self.count

    def adc_reset(self, cs: int) -> None:
        self.resets += 1

    def motor_write(self, cs: int, device: int, word: int) -> None:
        self.words.append(word)

    def motor_brake(self, cs: int, device: int, on: bool) -> None:
        self.brakes.append(on)


ks = st.floats(min_value=1e-3, max_value=10.0) | st.floats(min_value=-10.0, max_value=-1e-3)
offsets = st.floats(min_value=-100.0, max_value=100.0)


@given(k=ks, offset=offsets, count=st.integers(0, 255))
def test_adc_value_is_count_times_k_plus_offset_and_inverts_exactly(
    k: float, offset: float, count: int
) -> None:
    adc = Adc(RecordingBackend(count), 0, 1, k, offset)
    value = adc.read_value()
    assert value == pytest.approx(count * k + offset)
    assert adc.to_count(value) == count


@given(k=ks, offset=offsets, value=st.floats(-3000.0, 3000.0))
def test_adc_to_count_is_nearest_within_half_a_count_or_clamped(
    k: float, offset: float, value: float
) -> None:
    adc = Adc(RecordingBackend(), 0, 0, k, offset)
    count = adc.to_count(value)
    assert 0 <= count <= 255
    exact = (value - offset) / k
    if 0 <= exact <= 255:
        assert abs(count - exact) <= 0.5 + 1e-9
    else:
        assert count == (0 if exact < 0 else 255)


@given(k=st.floats(1e-3, 10.0), offset=offsets, a=st.floats(-3000, 3000), b=st.floats(-3000, 3000))
def test_adc_to_count_is_monotone(k: float, offset: float, a: float, b: float) -> None:
    adc = Adc(RecordingBackend(), 0, 0, k, offset)
    lo, hi = sorted((a, b))
    assert adc.to_count(lo) <= adc.to_count(hi)


def test_adc_init_tickles_the_reset_line_and_smooths_by_mean() -> None:
    backend = SimBackend()
    counts = iter([10, 20, 30, 40])

    class Seq(RecordingBackend):
        def adc_read(self, cs: int, device: int) -> int:
            return next(counts)

    seq = Seq()
    adc = Adc(seq, 2, 0, 0.5, 1.0)
    assert seq.resets == 1
    assert adc.read_smooth(4) == pytest.approx(25 * 0.5 + 1.0)
    with pytest.raises(ValueError, match="at least one"):
        adc.read_smooth(0)
    Adc(backend, 3, 0, 1.0, 0.0)
    assert backend.resets == {3: 1}


def test_adc_rejects_zero_k() -> None:
    with pytest.raises(ValueError, match="non-zero"):
        Adc(RecordingBackend(), 0, 0, 0.0, 0.0)


motor_ks = st.integers(1, 60) | st.integers(-60, -1)


@given(k=motor_ks, offset=st.integers(0, 255), speed=st.floats(-1e4, 1e4))
def test_motor_word_is_clamped_rounded_and_limited_flags_the_clamp(
    k: int, offset: int, speed: float
) -> None:
    backend = RecordingBackend()
    motor = Motor(backend, 0, 0, k, offset)
    cmd = motor.set_speed(speed)
    raw = k * speed + offset
    assert 0 <= cmd.word <= 255
    assert backend.words[-1] == cmd.word
    assert cmd.limited == (raw < 0 or raw > 255)
    if not cmd.limited:
        assert abs(cmd.word - raw) <= 0.5
    if abs(speed) <= motor.max_speed:
        assert not cmd.limited


@given(k=st.integers(1, 60), offset=st.integers(0, 255), a=st.floats(-1e3, 1e3),
       b=st.floats(-1e3, 1e3))
def test_motor_word_is_monotone_in_speed(k: int, offset: int, a: float, b: float) -> None:
    motor = Motor(RecordingBackend(), 0, 0, k, offset)
    lo, hi = sorted((a, b))
    assert motor.word_for(lo).word <= motor.word_for(hi).word


@given(k=motor_ks, offset=st.integers(0, 255),
       speed=st.floats(-1e4, 1e4) | st.just(math.nan))
def test_motor_drive_writes_what_set_speed_writes_and_returns_its_limited_flag(
    k: int, offset: int, speed: float
) -> None:
    a_backend, b_backend = RecordingBackend(), RecordingBackend()
    a, b = Motor(a_backend, 0, 0, k, offset), Motor(b_backend, 0, 0, k, offset)
    a.stop()
    b.stop()
    cmd = a.set_speed(speed)
    assert b.drive(speed) is cmd.limited
    assert b.last == cmd == a.last
    assert b_backend.words == a_backend.words
    assert b_backend.brakes == a_backend.brakes == [True, False]
    assert not b.braked


def test_motor_offset_binary_with_the_default_scale() -> None:
    backend = RecordingBackend()
    motor = Motor(backend, 0, 0, 21, 128)
    assert motor.set_speed(0.0) == MotorCommand(128, False)
    assert motor.set_speed(6.0) == MotorCommand(254, False)
    assert motor.set_speed(-6.0) == MotorCommand(2, False)
    assert motor.set_speed(6.1) == MotorCommand(255, True)
    assert motor.set_speed(-7.0) == MotorCommand(0, True)
    assert motor.set_speed(math.nan) == MotorCommand(128, True)
    assert motor.max_speed == pytest.approx(127 / 21)


def test_motor_stop_sets_brake_then_zero_word_and_set_speed_releases_it() -> None:
    backend = RecordingBackend()
    motor = Motor(backend, 0, 0, 21, 128)
    motor.stop()
    assert backend.brakes == [True]
    assert backend.words == [128]
    motor.set_speed(1.0)
    assert backend.words[-1] == 149
    assert backend.brakes == [True, False]
    motor.set_speed(2.0)
    assert backend.brakes == [True, False]  # no redundant brake writes


def test_sim_backend_rejects_unwired_addresses_and_bad_words() -> None:
    from hexotica.devices import JointParams, SimJoint

    backend = SimBackend()
    joint = SimJoint(JointParams(), random.Random(0), lambda: 0.0)
    backend.add_joint(1, 0, 4, joint)
    with pytest.raises(DeviceError, match="no ADC at cs 1 device 4"):
        backend.adc_read(1, 4)
    with pytest.raises(DeviceError, match=r"not 0\.\.255"):
        backend.motor_write(1, 4, 256)
    with pytest.raises(DeviceError, match="already wired"):
        backend.add_joint(1, 0, 5, joint)
    backend.motor_write(1, 4, 200)
    assert joint.word == 200


@given(st.floats(min_value=0.0, max_value=2.0**52, allow_nan=False))
def test_round_half_even_is_round_to_the_bit(x: float) -> None:
    from hexotica.devices.adc import round_half_even

    assert round_half_even(x) == round(x)


@pytest.mark.parametrize("n", [0, 1, 2, 127, 128, 254, 2**51, 2**52 - 1])
def test_round_half_even_breaks_ties_to_even_like_round(n: int) -> None:
    from hexotica.devices.adc import round_half_even

    for x in (n + 0.5, math.nextafter(n + 0.5, 0.0), math.nextafter(n + 0.5, math.inf), float(n)):
        assert round_half_even(x) == round(x), x


@pytest.mark.parametrize("raw", [0.5, 1.5, 2.5, 127.5, 128.5, 254.5, 200.49999999999997, 3.0])
def test_the_motor_words_inline_rounding_is_round_on_ties_too(raw: float) -> None:
    # Motor.drive spells round_half_even out (the 1 kHz path); ties go to even, as round()
    motor = Motor(RecordingBackend(), 0, 0, 1, 0)
    motor.drive(raw)  # k 1, offset 0: the speed is the raw word
    assert motor.last.word == round(raw) == motor.word_for(raw).word
