import asyncio

import pytest

from hexotica.control.description import MonitorParams
from hexotica.control.monitors import JointMonitor
from hexotica.devices import JointFault
from hexotica.proto import ErrorCode, Severity
from hexotica.runtime import run_virtual
from tests.rigs import make_legs

PARAMS = MonitorParams(
    window=0.3, command_threshold=0.5, idle_threshold=0.1, angle_change=0.06, settle=0.15
)


def feed(mon: JointMonitor, samples: list[tuple[float, float, float]]) -> list[ErrorCode | None]:
    return [mon.check(t, a, c) for t, a, c in samples]


def test_commanded_joint_that_does_not_move_fires_after_the_window() -> None:
    mon = JointMonitor(PARAMS, -1, 1)
    out = feed(mon, [(k * 0.01, 0.2, 1.0) for k in range(40)])
    first = out.index(ErrorCode.ANG_NO_CHG)
    assert first == 30  # 0.30 s after the command began


def test_progress_rearms_the_no_change_window() -> None:
    mon = JointMonitor(PARAMS, -1, 1)
    # creeping at 0.25 rad/s: 0.06 rad every 0.24 s, always inside the window
    out = feed(mon, [(k * 0.01, k * 0.0025, 1.0) for k in range(200)])
    assert ErrorCode.ANG_NO_CHG not in out


def test_angle_changing_with_no_command_fires_after_settling() -> None:
    mon = JointMonitor(PARAMS, -1, 1)
    # coasting right after a stop is allowed...
    coast = [(k * 0.01, k * 0.004, 0.0) for k in range(15)]
    assert ErrorCode.ANG_CHG_NO_CMD not in feed(mon, coast)
    # ...but once settled, drifting 0.06 rad is a runaway
    out = feed(mon, [(0.15 + k * 0.01, 0.06 + k * 0.01, 0.0) for k in range(10)])
    assert ErrorCode.ANG_CHG_NO_CMD in out


def test_out_of_range_fires_at_once() -> None:
    mon = JointMonitor(PARAMS, -1, 1)
    assert mon.check(0.0, 1.01, 0.0) == ErrorCode.ANG_OUT_OF_RNG
    assert mon.check(0.0, -1.01, 0.0) == ErrorCode.ANG_OUT_OF_RNG
    assert mon.check(0.0, 0.99, 0.0) is None


async def walk_with_fault(
    fault: JointFault | None, joint: int, walking: bool, speed: float = 100.0
) -> tuple[int, int, Severity, bool]:
    rig = make_legs(1)
    rig.handlers.start()
    leg = rig.legs[0]
    if walking:
        leg.start_stepping(speed)
    await asyncio.sleep(1.0)
    assert leg.errors.record.severity == Severity.NONE  # healthy until the fault
    if fault is not None:
        rig.joints[0][joint].inject(fault)
    await asyncio.sleep(2.0)
    await rig.handlers.stop()
    rec = leg.errors.record
    return rec.num, rec.angle, rec.severity, leg.moving


@pytest.mark.parametrize(
    ("fault", "joint", "walking", "code"),
    [
        (JointFault.BLOCKED, 1, True, ErrorCode.ANG_NO_CHG),
        (JointFault.DEAD_MOTOR, 2, True, ErrorCode.ANG_NO_CHG),
        (JointFault.RUNAWAY, 0, False, ErrorCode.ANG_CHG_NO_CMD),
        (JointFault.POT_DISCONNECTED, 2, True, ErrorCode.ANG_OUT_OF_RNG),
        (JointFault.POT_DISCONNECTED, 0, False, ErrorCode.ANG_OUT_OF_RNG),
        # a runaway femur while walking lifts the foot out of its box before the femur
        # leaves its range
        (JointFault.RUNAWAY, 1, True, ErrorCode.POS_OUT_OF_RNG),
    ],
    ids=["blocked", "dead-motor", "runaway-idle", "pot-walking", "pot-idle", "runaway-walking"],
)
def test_each_monitor_fires_on_its_fault_and_stops_the_leg(
    fault: JointFault, joint: int, walking: bool, code: ErrorCode
) -> None:
    num, angle, severity, moving = run_virtual(walk_with_fault(fault, joint, walking))
    assert num == code
    assert severity == Severity.STOP
    if code != ErrorCode.POS_OUT_OF_RNG:
        assert angle == joint
    assert not moving


def test_a_speed_the_joints_cannot_follow_latches_a_warning_and_keeps_walking() -> None:
    async def main() -> tuple[int, Severity, bool]:
        rig = make_legs(1)
        rig.handlers.start()
        rig.legs[0].start_stepping(255)
        await asyncio.sleep(2.0)
        await asyncio.sleep(0)
        rec = rig.legs[0].errors.record
        moving = rig.legs[0].moving
        await rig.handlers.stop()
        return rec.num, rec.severity, moving

    assert run_virtual(main()) == (ErrorCode.MTR_SPD_LTD, Severity.WARNING, True)


def test_no_monitor_fires_on_a_healthy_walk_of_a_whole_slave() -> None:
    async def main() -> list[Severity]:
        rig = make_legs(6, seed=7)  # one slave driving all six legs
        rig.handlers.start()
        for leg in rig.legs:
            leg.start_stepping(100)
        for alpha in (0.0, 1.0, -2.0, 3.1416):  # changes of direction mid-walk
            for leg in rig.legs:
                leg.adjust_via_points(alpha)
            await asyncio.sleep(1.5)
        for leg in rig.legs:
            leg.stop()  # then standing still, braked
        await asyncio.sleep(1.0)
        await rig.handlers.stop()
        return [leg.errors.record.severity for leg in rig.legs]

    assert run_virtual(main()) == [Severity.NONE] * 6
