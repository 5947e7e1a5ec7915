"""The fast paths a simulation offers are declared Protocols, used by name; the joint's clock
is injected, the fast one included."""

import random

from hexotica.control import description
from hexotica.control.simulated import simulated_backend
from hexotica.devices import (
    Adc,
    CallbackStream,
    JointParams,
    JointShortcuts,
    MemoryStream,
    Motor,
    SimBackend,
    SimBus,
    SimJoint,
    StampedStream,
)
from hexotica.devices.sim_joint_reference import ReferenceBackend
from hexotica.runtime import VirtualClock, run_virtual


class _Counting:
    """A backend of the four Backend methods only, counting its calls."""

    def __init__(self, joint: SimJoint) -> None:
        self.joint = joint
        self.reads = 0
        self.writes = 0

    def adc_read(self, cs: int, device: int) -> int:
        self.reads += 1
        return self.joint.pot_count()

    def adc_reset(self, cs: int) -> None:
        pass

    def motor_write(self, cs: int, device: int, word: int) -> None:
        self.writes += 1
        self.joint.command(word)

    def motor_brake(self, cs: int, device: int, on: bool) -> None:
        self.joint.set_brake(on)


class _Offering(_Counting):
    """The same, offering its joint through JointShortcuts."""

    def adc_joint(self, cs: int, device: int) -> SimJoint | None:
        return self.joint

    def motor_joint(self, cs: int, device: int) -> SimJoint | None:
        return self.joint


def _joint() -> SimJoint:
    return SimJoint(JointParams(pot_noise_counts=0.0), random.Random(0), lambda: 0.0)


def test_a_backend_that_offers_joint_shortcuts_is_called_directly_and_others_are_not() -> None:
    assert isinstance(SimBackend(), JointShortcuts)
    assert not isinstance(ReferenceBackend(), JointShortcuts)
    for backend, through_backend in ((_Counting(_joint()), 1), (_Offering(_joint()), 0)):
        adc = Adc(backend, 0, 0, 0.01, 0.0)
        motor = Motor(backend, 0, 1, 21, 128)
        adc.read_count()
        motor.drive(0.5)
        assert (backend.reads, backend.writes) == (through_backend, through_backend)


def test_a_bus_drop_is_a_callback_stream_and_stamps_its_arrivals_a_memory_stream_neither() -> None:
    bus = SimBus(115200)
    drop = bus.attach("a")
    assert isinstance(drop, CallbackStream)
    assert isinstance(drop, StampedStream)
    assert not isinstance(MemoryStream("m"), CallbackStream)
    bus.close()


def test_the_joint_reads_the_fast_clock_it_was_handed_and_never_looks_for_one() -> None:
    cell = VirtualClock(0.0)
    calls = []

    def clock() -> float:
        calls.append(cell.now)
        return cell.now

    p = JointParams(pot_noise_counts=0.0)
    fast = SimJoint(p, random.Random(0), clock, cell)
    slow = SimJoint(p, random.Random(0), clock)
    calls.clear()
    cell.now = 0.5
    fast.command(200)
    fast.pot_count()
    assert calls == []  # read as a field
    slow.command(200)
    slow.pot_count()
    assert calls == [0.5, 0.5]  # called: nothing found behind its back


def test_the_simulated_backend_hands_its_joints_a_virtual_loop_s_clock() -> None:
    async def main() -> None:
        import asyncio

        loop = asyncio.get_running_loop()
        _, joints = simulated_backend(description.load(), 2, loop.time, 0, 1)
        assert all(isinstance(j._vclock, VirtualClock) for leg in joints for j in leg)

    run_virtual(main())
    _, joints = simulated_backend(description.load(), 1, lambda: 0.0)
    assert all(j._vclock is None for leg in joints for j in leg)
