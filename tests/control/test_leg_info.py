import asyncio
import math

import pytest

from hexotica.control import description
from hexotica.control.description import Module, Side
from hexotica.control.leg import Leg
from hexotica.control.leg_info import (
    LegErrorLatched,
    LegFault,
    LegInfo,
    LegMode,
    LegRefused,
    LegUnreachable,
    NoAnswer,
    RemoteLegs,
    leg_info_dirn,
    leg_info_quit,
    survey,
)
from hexotica.devices import JointFault
from hexotica.node.bus_master import SlaveUnreachable
from hexotica.proto import (
    ALL_LEGS,
    Ack,
    Dirn,
    ErrorCode,
    ErrorRecord,
    Instruction,
    Message,
    MoveLeg,
    Nak,
    NakReason,
    Quit,
    ReqStatus,
    Severity,
    SndStatus,
    StartLeg,
    StopLeg,
)
from hexotica.runtime import run_virtual
from tests.rigs import BusRig, on_bus

SPEED = 100  # mm/s


async def wait_in_position(leg: LegInfo, within: float = 5.0, poll: float = 0.02) -> float:
    """Virtual seconds until chk_pos says True, polling as a gait would."""
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    while loop.time() - t0 < within:
        if await leg.in_position():
            return loop.time() - t0
        await asyncio.sleep(poll)
    return math.inf


def test_a_move_reaches_its_via_point_and_chk_pos_says_so() -> None:
    async def t(rig: BusRig) -> None:
        legs = RemoteLegs(rig.master, rig.desc)
        leg = legs.get(Module.MID, Side.LEFT)
        assert (leg.slave_num, leg.leg_num) == (2, 1)
        await leg.move(2, SPEED)
        assert (leg.via_ndx, leg.speed) == (2, SPEED)
        assert await leg.in_position() is False  # on its way
        assert await wait_in_position(leg) < 2.0
        target = rig.nodes[2].legs[1].adj_via_pts[2]
        assert math.dist(rig.true_foot(2, 1), target) < 0.005
        assert leg.recoveries == 0
        assert leg.last_status is not None
        assert leg.last_status.in_pos

    on_bus(t)


def is_moving(leg: Leg) -> bool:
    return leg.moving


def test_crash_recovery_a_restarted_slave_is_sent_the_move_again_and_the_leg_gets_there() -> None:
    async def t(rig: BusRig) -> None:
        legs = RemoteLegs(rig.master, rig.desc)
        await legs.dirn(0.4)
        leg = legs.get(Module.REAR, Side.RIGHT)
        await leg.move(3, 60)
        await asyncio.sleep(0.25)  # part of the way
        assert rig.nodes[3].legs[0].moving
        fresh = await rig.restart(3)  # a slave that has forgotten it was moving
        assert not is_moving(fresh.legs[0])  # a call: mypy would keep the narrowing past awaits
        assert fresh.legs[0].alpha == 0.0
        assert await leg.in_position() is False
        assert leg.recoveries == 1
        # the direction went first (a restarted slave has lost it too), then the move
        assert fresh.legs[0].alpha == pytest.approx(0.4, abs=1e-4)
        assert is_moving(fresh.legs[0])
        assert fresh.legs[0].via_ndx == 3
        assert await wait_in_position(leg) < 3.0
        assert leg.recoveries == 1
        target = fresh.legs[0].adj_via_pts[3]
        assert math.dist(rig.true_foot(3, 0), target) < 0.005
        # the other leg of that slave had never been moved: nothing to recover
        assert not fresh.legs[1].moving

    on_bus(t)


def test_a_nak_is_a_leg_refused_naming_the_reason() -> None:
    async def t(rig: BusRig) -> None:
        ghost = LegInfo(rig.master, 1, 4, Side.RIGHT, Module.FRONT)
        with pytest.raises(LegRefused) as exc:
            await ghost.move(0, SPEED)
        assert exc.value.reason == NakReason.NO_SUCH_LEG
        assert (exc.value.slave, exc.value.leg) == (1, 4)
        assert "NO_SUCH_LEG" in str(exc.value)
        with pytest.raises(LegRefused):
            await ghost.status()
        legs = RemoteLegs(rig.master, rig.desc)
        with pytest.raises(LegRefused):  # survey stops at the first fault
            await survey([*legs, ghost])
        assert len(await survey(legs)) == 6

    on_bus(t)


def test_a_stop_error_is_surfaced_and_resume_clears_it_and_moves_on() -> None:
    async def t(rig: BusRig) -> None:
        leg = RemoteLegs(rig.master, rig.desc).get(Module.FRONT, Side.RIGHT)
        rig.joints[1][0][1].inject(JointFault.BLOCKED)  # the femur cannot move
        await leg.move(3, SPEED)
        with pytest.raises(LegErrorLatched) as exc:
            await wait_in_position(leg)
        err = exc.value.error
        assert exc.value.severity == Severity.STOP
        assert (err.num, err.leg, err.angle) == (ErrorCode.ANG_NO_CHG, 0, 1)
        assert isinstance(exc.value, LegFault)
        rig.joints[1][0][1].clear()
        await leg.resume()  # the STOP was reported, so this move clears it
        assert leg.recoveries == 0
        assert await wait_in_position(leg) < 3.0

    on_bus(t)


def test_a_fatal_error_is_surfaced_and_the_slave_refuses_to_move_the_leg() -> None:
    async def t(rig: BusRig) -> None:
        leg = RemoteLegs(rig.master, rig.desc).get(Module.MID, Side.RIGHT)
        await leg.move(1, SPEED)
        rig.nodes[2].legs[0].errors.notify(ErrorCode.POS_OUT_OF_RNG, 0, 2, Severity.FATAL)
        await asyncio.sleep(0.05)
        with pytest.raises(LegErrorLatched) as exc:
            await leg.in_position()
        assert exc.value.severity == Severity.FATAL
        with pytest.raises(LegRefused) as refused:
            await leg.resume()
        assert refused.value.reason == NakReason.FATAL_LATCHED

    on_bus(t)


@pytest.mark.pure_only
def test_a_slave_whose_control_loop_died_is_a_fatal_error_naming_the_slave_and_leg() -> None:
    async def t(rig: BusRig) -> None:
        legs = RemoteLegs(rig.master, rig.desc)
        right, left = legs.get(Module.MID, Side.RIGHT), legs.get(Module.MID, Side.LEFT)
        await right.move(1, SPEED)
        await left.move(1, SPEED)

        def boom() -> None:
            raise RuntimeError("tick")

        rig.nodes[2].legs[0].pd_tick = boom  # type: ignore[method-assign]
        await asyncio.sleep(0.05)
        for leg, num in ((right, 0), (left, 1)):
            with pytest.raises(LegErrorLatched) as exc:
                await leg.in_position()
            assert (exc.value.slave, exc.value.leg) == (2, num)
            assert exc.value.severity == Severity.FATAL
            assert exc.value.error.num == ErrorCode.CTL_LOOP_FAILED
            assert str(exc.value).startswith(f"slave 2 leg {num}: FATAL: ERR_CTL_LOOP_FAILED")
            assert "control loop" in str(exc.value)
        with pytest.raises(LegRefused) as refused:
            await right.resume()
        assert refused.value.reason == NakReason.FATAL_LATCHED
        # the other slaves' loops are alive
        assert await legs.get(Module.FRONT, Side.LEFT).status() is not None
        assert rig.nodes[1].failure is None

    on_bus(t)


@pytest.mark.pure_only
def test_a_silent_slave_is_a_leg_unreachable_caused_by_the_masters_error() -> None:
    async def t(rig: BusRig) -> None:
        leg = RemoteLegs(rig.master, rig.desc).get(Module.FRONT, Side.LEFT)
        rig.silence(1)
        with pytest.raises(LegUnreachable) as exc:
            await leg.move(0, SPEED)
        assert isinstance(exc.value.__cause__, SlaveUnreachable)
        assert (exc.value.slave, exc.value.leg) == (1, 1)

    on_bus(t, retries=1)


def test_a_stepping_leg_that_lost_its_start_is_started_again() -> None:
    async def t(rig: BusRig) -> None:
        leg = RemoteLegs(rig.master, rig.desc).get(Module.FRONT, Side.LEFT)
        await leg.start(SPEED)
        await asyncio.sleep(0.1)
        assert rig.nodes[1].legs[1].step_flag
        fresh = await rig.restart(1)
        await leg.in_position()
        assert leg.recoveries == 1
        assert fresh.legs[1].step_flag
        await leg.stop()
        assert not fresh.legs[1].moving
        with pytest.raises(LegFault, match="without a move"):
            await leg.in_position()

    on_bus(t)


def test_after_start_chk_pos_says_when_the_stepping_leg_is_at_a_via_point() -> None:
    async def t(rig: BusRig) -> None:
        leg = RemoteLegs(rig.master, rig.desc).get(Module.MID, Side.RIGHT)
        await leg.start(SPEED)
        arrivals: list[int] = []
        loop = asyncio.get_running_loop()
        end = loop.time() + 3.0
        while loop.time() < end:  # as a gait polls, 50 Hz
            if await leg.in_position():
                assert leg.last_status is not None
                via = leg.last_status.via
                if not arrivals or arrivals[-1] != via:
                    arrivals.append(via)
                    # the foot really reached the via point it reports
                    target = rig.nodes[2].legs[0].adj_via_pts[via]
                    assert math.dist(rig.true_foot(2, 0), target) < 0.01
            await asyncio.sleep(0.02)
        assert len(arrivals) >= 4
        assert arrivals == [(arrivals[0] + k) % 4 for k in range(len(arrivals))]
        assert leg.recoveries == 0
        assert rig.nodes[2].legs[0].step_flag

    on_bus(t)


def test_too_fast_a_walk_is_a_warning_not_an_exception() -> None:
    async def t(rig: BusRig) -> None:
        leg = RemoteLegs(rig.master, rig.desc).get(Module.MID, Side.LEFT)
        await leg.start(255)
        for _ in range(40):  # 2 s of chk_pos, as a gait polls
            await leg.in_position()
            await asyncio.sleep(0.05)
        assert leg.warnings >= 1
        assert leg.last_error.num == ErrorCode.MTR_SPD_LTD
        assert leg.last_error.severity == Severity.WARNING
        assert leg.recoveries == 0  # it kept walking
        assert rig.nodes[2].legs[1].moving

    on_bus(t)


def test_direction_stop_and_quit_over_every_slave() -> None:
    async def t(rig: BusRig) -> None:
        legs = RemoteLegs(rig.master, rig.desc)
        assert len(legs) == 6
        assert [leg.slave_num for leg in legs] == [1, 1, 2, 2, 3, 3]
        assert legs[5].ident.side == Side.LEFT
        await legs.dirn(-0.3)
        assert all(leg.alpha == -0.3 for leg in legs)
        assert all(n.legs[1].alpha == pytest.approx(-0.3, abs=1e-4) for n in rig.nodes.values())
        for leg in legs:
            await leg.move(1, SPEED)
        await legs.stop_all()
        assert not any(l.moving for n in rig.nodes.values() for l in n.legs)  # noqa: E741
        await leg_info_dirn(rig.master, 2, 0.1)
        await leg_info_quit(rig.master, 2)
        assert rig.nodes[2].quit.is_set()
        await legs.quit_all()
        assert all(n.quit.is_set() for n in rig.nodes.values())

    on_bus(t)


# -- against a scripted Requester: the chk_pos decisions, without a bus ------------------------


class Script:
    """A Requester that answers REQ_STATUS from a list and ACKs everything else."""

    def __init__(self, statuses: list[SndStatus]) -> None:
        self.statuses = statuses
        self.sent: list[tuple[int, Message]] = []

    async def request(self, addr: int, message: Message) -> Message:
        self.sent.append((addr, message))
        if isinstance(message, ReqStatus):
            return self.statuses.pop(0)
        assert not isinstance(message, SndStatus | Ack | Nak)
        return Ack(Instruction(message.instruction))

    async def broadcast(self, message: Message) -> None:
        self.sent.append((0, message))


def status(via: int, in_pos: bool, moving: bool, err: ErrorRecord = ErrorRecord.NONE) -> SndStatus:
    return SndStatus(leg=1, via=via, in_pos=in_pos, moving=moving, error=err)


@pytest.mark.parametrize(
    ("reply", "answer", "resent"),
    [
        (status(2, True, False), True, False),  # there
        (status(2, True, True), True, False),  # there, its move flag still set (seed: TRUE)
        (status(2, False, True), False, False),  # on its way
        (status(1, True, False), False, True),  # another via point: lost the move
        (status(2, False, False), False, True),  # not moving, not there: a restarted slave
        (status(0, False, False), False, True),
        (status(2, True, False, ErrorRecord(10, 1, 0, Severity.WARNING, True)), True, False),
    ],
)
def test_chk_pos_decides_from_the_status(reply: SndStatus, answer: bool, resent: bool) -> None:
    async def main() -> None:
        bus = Script([reply])
        leg = LegInfo(bus, 7, 1, Side.LEFT, Module.REAR)
        leg.alpha = 0.2
        await leg.move(2, 50)
        bus.sent.clear()
        assert await leg.in_position() is answer
        expect: list[tuple[int, Message]] = [(7, ReqStatus(1))]
        if resent:
            expect += [(7, Dirn(1, 0.2)), (7, MoveLeg(1, 2, 50))]
        assert bus.sent == expect
        assert leg.recoveries == int(resent)

    run_virtual(main())


def test_a_latched_stop_raises_without_resending() -> None:
    async def main() -> None:
        stop = ErrorRecord(0, 1, 2, Severity.STOP, True)
        bus = Script([status(2, False, False, stop)])
        leg = LegInfo(bus, 7, 1, Side.LEFT, Module.REAR)
        await leg.move(2, 50)
        with pytest.raises(LegErrorLatched) as exc:
            await leg.in_position()
        assert exc.value.error == stop
        assert bus.sent[-1] == (7, ReqStatus(1))
        assert leg.last_error == stop

    run_virtual(main())


def test_a_no_answer_that_does_not_name_the_slave_is_prefixed_with_it() -> None:
    class Dead:
        async def request(self, addr: int, message: Message) -> Message:
            raise NoAnswer("line closed")

        async def broadcast(self, message: Message) -> None:
            pass

    async def main() -> None:
        leg = LegInfo(Dead(), 4, 1, Side.RIGHT, Module.FRONT)
        with pytest.raises(LegUnreachable, match=r"^slave 4 leg 1: line closed$"):
            await leg.stop()

    run_virtual(main())


def test_a_requester_without_an_answer_becomes_leg_unreachable() -> None:
    class Dead:
        async def request(self, addr: int, message: Message) -> Message:
            raise NoAnswer(f"slave {addr} is gone")

        async def broadcast(self, message: Message) -> None:
            pass

    async def main() -> None:
        leg = LegInfo(Dead(), 4, 0, Side.RIGHT, Module.FRONT)
        # the slave is named once, not "slave 4 leg 0: slave 4 is gone"
        with pytest.raises(LegUnreachable, match=r"^slave 4 leg 0 is gone$"):
            await leg.stop()
        legs = RemoteLegs(Dead(), description.load())
        await legs.stop_all()  # a broadcast needs no answer
        await legs.quit_all()
        with pytest.raises(LegUnreachable, match=r"^slave 1 is gone$"):  # no leg: just the slave
            await legs.quit_all(broadcast=False)

    run_virtual(main())


def test_messages_a_leg_sends() -> None:
    async def main() -> None:
        bus = Script([])
        leg = LegInfo(bus, 3, 0, Side.RIGHT, Module.MID)
        await leg.start(40)
        await leg.stop()
        await leg.dirn(1.0)
        await leg_info_dirn(bus, 3, -1.0)
        await leg_info_quit(bus, 3)
        assert bus.sent == [
            (3, StartLeg(0, 40)),
            (3, StopLeg(0)),
            (3, Dirn(0, 1.0)),
            (3, Dirn(ALL_LEGS, -1.0)),
            (3, Quit()),
        ]

    run_virtual(main())


def test_the_mode_says_what_the_leg_was_last_told() -> None:
    async def main() -> None:
        bus = Script([])
        legs = RemoteLegs(bus, description.load())
        leg = legs[2]

        def mode() -> LegMode:
            return leg.mode

        assert mode() is LegMode.IDLE
        await leg.move(1, 40)
        assert mode() is LegMode.MOVE
        await leg.start(40)
        assert mode() is LegMode.STEP
        await leg.stop()
        assert mode() is LegMode.IDLE
        await leg.move(0, 40)
        await legs.stop_all()
        assert all(each.mode is LegMode.IDLE for each in legs)

    run_virtual(main())


def test_a_reply_that_answers_another_request_is_a_leg_fault() -> None:
    # the reply table (hexotica.proto.replies): an ACK of STOP_LEG does not acknowledge a
    # MOVE_LEG, and a status of leg 0 does not answer REQ_STATUS for leg 1
    class Confused:
        async def request(self, addr: int, message: Message) -> Message:
            if isinstance(message, ReqStatus):
                return SndStatus(leg=0, via=0, in_pos=True, moving=False, error=ErrorRecord.NONE)
            return Ack(Instruction.STOP_LEG)

        async def broadcast(self, message: Message) -> None:
            pass

    async def main() -> None:
        leg = LegInfo(Confused(), 7, 1, Side.LEFT, Module.REAR)
        with pytest.raises(LegFault, match="unexpected reply"):
            await leg.move(2, 50)
        await leg.stop()  # the ACK of STOP_LEG does answer a STOP_LEG
        with pytest.raises(LegFault, match="unexpected reply"):
            await leg.status()

    run_virtual(main())
