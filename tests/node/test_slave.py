import asyncio
import binascii
import math
from collections.abc import Callable

import pytest
from cobs import cobs
from hypothesis import given, settings
from hypothesis import strategies as st

from hexotica.control import description
from hexotica.devices import JointFault, stream_pair
from hexotica.node.slave import SlaveFailed, simulated_slave
from hexotica.proto import (
    ALL_LEGS,
    Ack,
    Dirn,
    ErrorCode,
    ErrorRecord,
    Frame,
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
    encode,
)
from hexotica.runtime import run_virtual
from tests.rigs import SlavePair, with_slave

ADDR = 2  # with_slave's default address


def raw_frame(payload: bytes, *, addr: int = ADDR, seq: int = 200, ctl: int = 0x40) -> bytes:
    """A frame built by hand from PROTOCOL.md section 1, for payloads the API refuses."""
    body = bytes([ctl, addr, seq, len(payload)]) + payload
    crc = binascii.crc_hqx(body, 0xFFFF)
    return b"\0" + bytes(cobs.encode(body + crc.to_bytes(2, "big"))) + b"\0"


async def wait_status(m: SlavePair, cond: Callable[[SndStatus], bool], within: float) -> SndStatus:
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    while True:
        st = await m.status()
        if cond(st) or loop.time() - t0 > within:
            return st
        await asyncio.sleep(0.05)


def test_move_leg_is_acked_and_the_leg_reaches_the_via_point() -> None:
    async def t(m: SlavePair) -> None:
        assert await m.reply(MoveLeg(0, 2, 100)) == Ack(Instruction.MOVE_LEG)
        st = await m.status()
        assert (st.via, st.moving, st.in_pos) == (2, True, False)
        st = await wait_status(m, lambda s: s.in_pos, 2.0)
        assert (st.via, st.moving, st.in_pos) == (2, False, True)
        assert st.error == ErrorRecord.NONE

    with_slave(t)


def test_start_and_stop_leg_for_one_leg_and_for_every_leg() -> None:
    async def t(m: SlavePair) -> None:
        assert await m.reply(StartLeg(1, 100)) == Ack(Instruction.START_LEG)
        assert (await m.status(1)).moving
        assert not (await m.status(0)).moving
        assert await m.reply(StartLeg(ALL_LEGS, 100)) == Ack(Instruction.START_LEG)
        await asyncio.sleep(1.0)
        vias = {(await m.status(0)).via, (await m.status(1)).via}
        assert all(leg.moving for leg in m.node.legs)
        assert await m.reply(StopLeg(0)) == Ack(Instruction.STOP_LEG)
        assert not (await m.status(0)).moving
        assert (await m.status(1)).moving
        assert await m.reply(StopLeg(ALL_LEGS)) == Ack(Instruction.STOP_LEG)
        assert not any(leg.moving for leg in m.node.legs)
        assert all(j.braked for row in m.joints for j in row)
        assert vias <= {0, 1, 2, 3}

    with_slave(t)


def test_dirn_turns_the_via_points() -> None:
    async def t(m: SlavePair) -> None:
        before = list(m.node.legs[1].adj_via_pts)
        assert await m.reply(Dirn(1, 0.7)) == Ack(Instruction.DIRN)
        assert m.node.legs[1].alpha == pytest.approx(0.7)
        assert m.node.legs[1].adj_via_pts != before
        assert m.node.legs[0].alpha == 0.0
        assert await m.reply(Dirn(ALL_LEGS, -0.3)) == Ack(Instruction.DIRN)
        assert [leg.alpha for leg in m.node.legs] == pytest.approx([-0.3, -0.3])

    with_slave(t)


def test_quit_is_acked_then_the_legs_stop_and_serving_ends() -> None:
    async def t(m: SlavePair) -> None:
        await m.reply(StartLeg(ALL_LEGS, 100))
        await asyncio.sleep(0.2)
        assert await m.reply(Quit()) == Ack(Instruction.QUIT)
        await asyncio.sleep(0.01)
        assert m.node.quit.is_set()
        assert not any(leg.moving for leg in m.node.legs)
        assert all(j.braked for row in m.joints for j in row)
        assert m.node.handlers.trajectory.state.value == "stopped"

    with_slave(t)


def test_no_such_leg() -> None:
    async def t(m: SlavePair) -> None:
        for msg in (MoveLeg(2, 0, 50), StartLeg(7, 50), StopLeg(2), ReqStatus(2), Dirn(3, 0.1)):
            reply = await m.reply(msg)
            assert reply == Nak(int(msg.instruction), NakReason.NO_SUCH_LEG)

    with_slave(t)


def test_unknown_instruction_and_bad_values_are_naked() -> None:
    async def t(m: SlavePair) -> None:
        f = await m.send_raw(raw_frame(bytes([0x42, 0])))
        assert f is not None
        assert f.message == Nak(0x42, NakReason.UNKNOWN_INSTRUCTION)
        f = await m.send_raw(raw_frame(bytes([0x01, 0, 4, 100]), seq=201))  # via 4
        assert f is not None
        assert f.message == Nak(0x01, NakReason.BAD_VALUE)
        f = await m.send_raw(raw_frame(bytes([0x03, 0, 0]), seq=202))  # STOP_LEG, len 3
        assert f is not None
        assert f.message == Nak(0x03, NakReason.BAD_VALUE)
        f = await m.send_raw(raw_frame(bytes([0x01, ALL_LEGS, 0, 100]), seq=203))
        assert f is not None
        assert f.message == Nak(0x01, NakReason.BAD_VALUE)
        # a slave-to-master message sent as a request is not an instruction for a slave
        f = await m.send_raw(raw_frame(bytes([0x05, 0, 0, 0, 0, 0, 0, 0, 0, 0]), seq=204))
        assert f is not None
        assert f.message == Nak(0x05, NakReason.UNKNOWN_INSTRUCTION)
        assert m.node.stats.executed == 0

    with_slave(t)


def test_fatal_error_refuses_motion_with_nak_4_but_not_stop_or_status() -> None:
    async def t(m: SlavePair) -> None:
        m.node.legs[1].errors.notify(ErrorCode.ANG_NO_CHG, 1, 2, Severity.FATAL)
        assert await m.reply(MoveLeg(1, 0, 50)) == Nak(1, NakReason.FATAL_LATCHED)
        assert await m.reply(StartLeg(1, 50)) == Nak(2, NakReason.FATAL_LATCHED)
        # every-leg requests are refused as a whole
        assert await m.reply(StartLeg(ALL_LEGS, 50)) == Nak(2, NakReason.FATAL_LATCHED)
        assert not m.node.legs[0].moving
        assert await m.reply(StopLeg(1)) == Ack(Instruction.STOP_LEG)
        st = await m.status(1)
        assert st.error == ErrorRecord(int(ErrorCode.ANG_NO_CHG), 1, 2, Severity.FATAL, True)
        assert not (await m.status(1)).error.new
        # reported, still never cleared over the bus
        assert await m.reply(MoveLeg(1, 0, 50)) == Nak(1, NakReason.FATAL_LATCHED)
        # the other leg is unaffected
        assert await m.reply(MoveLeg(0, 0, 50)) == Ack(Instruction.MOVE_LEG)

    with_slave(t)


def test_a_stop_error_reaches_the_master_and_the_next_move_after_it_clears_it() -> None:
    async def t(m: SlavePair) -> None:
        await m.reply(StartLeg(0, 100))
        await asyncio.sleep(0.5)
        m.joints[0][1].inject(JointFault.BLOCKED)
        await asyncio.sleep(1.0)
        assert not m.node.legs[0].moving  # STOP stopped it
        # a MOVE before the master has seen the error: ACKed, leg stays stopped
        assert await m.reply(MoveLeg(0, 0, 100)) == Ack(Instruction.MOVE_LEG)
        st = await m.status()
        assert not st.moving
        assert (st.error.num, st.error.severity, st.error.new) == (0, Severity.STOP, True)
        st = await m.status()
        assert st.error.new is False  # reporting cleared the flag
        m.joints[0][1].clear()
        assert await m.reply(MoveLeg(0, 0, 100)) == Ack(Instruction.MOVE_LEG)
        st = await m.status()
        assert st.moving
        assert st.error == ErrorRecord.NONE

    with_slave(t)


def test_a_retried_request_is_answered_from_the_cache_and_executed_once() -> None:
    async def t(m: SlavePair) -> None:
        first = await m.send(MoveLeg(0, 1, 100), seq=9)
        executed = m.node.stats.executed
        await asyncio.sleep(2.0)  # the move completes
        m.node.legs[0].stop()
        again = await m.send(MoveLeg(0, 1, 100), seq=9)
        assert first == again
        assert m.node.stats.executed == executed
        assert m.node.stats.retries == 1
        assert not m.node.legs[0].moving  # not moved again
        # same seq, different request: a new request
        assert await m.send(MoveLeg(0, 2, 100), seq=9) is not None
        assert m.node.stats.executed == executed + 1
        # a status retry gets the very same status, not a second report
        m.node.legs[0].errors.notify(ErrorCode.MTR_SPD_LTD, 0, 1)
        s1 = await m.send(ReqStatus(0), seq=10)
        s2 = await m.send(ReqStatus(0), seq=10)
        assert s1 is not None
        assert s1 == s2
        assert isinstance(s1.message, SndStatus)
        assert s1.message.error.new
        s3 = await m.send(ReqStatus(0), seq=11)
        assert s3 is not None
        assert isinstance(s3.message, SndStatus)
        assert not s3.message.error.new

    with_slave(t)


def test_a_retried_bad_request_gets_the_same_nak() -> None:
    async def t(m: SlavePair) -> None:
        a = await m.send(ReqStatus(5), seq=77)
        b = await m.send(ReqStatus(5), seq=77)
        assert a is not None
        assert a == b
        assert isinstance(a.message, Nak)
        assert m.node.stats.retries == 1

    with_slave(t)


def test_silent_for_other_addresses_replies_and_malformed_frames() -> None:
    async def t(m: SlavePair) -> None:
        assert await m.send(StartLeg(0, 100), addr=ADDR + 1) is None
        assert await m.send(ReqStatus(0), addr=1) is None
        # another slave's reply on the line
        other = encode(Frame(addr=3, seq=4, message=Ack(Instruction.STOP_LEG), reply=True))
        assert await m.send_raw(other) is None
        # a frame for us with a bad CRC, a truncated one, and garbage
        good = encode(Frame(addr=ADDR, seq=50, message=StartLeg(0, 100)))
        bad_crc = bytearray(good)
        bad_crc[-3] ^= 0x01
        assert await m.send_raw(bytes(bad_crc)) is None
        assert await m.send_raw(good[:-4] + b"\0") is None
        assert await m.send_raw(b"\x13\x37garbage\xff\0\0\x05") is None
        # a unicast to addr 0 is malformed framing too
        assert await m.send_raw(raw_frame(bytes([0x04, 0]), addr=0)) is None
        assert not any(leg.moving for leg in m.node.legs)
        assert m.node.stats.executed == 0
        # and the slave still answers the next good request
        assert await m.reply(ReqStatus(0)) is not None

    with_slave(t)


def test_broadcasts_execute_without_a_reply() -> None:
    async def t(m: SlavePair) -> None:
        await m.reply(StartLeg(ALL_LEGS, 100))
        assert await m.send(Dirn(ALL_LEGS, 0.5), bcast=True) is None
        assert [leg.alpha for leg in m.node.legs] == pytest.approx([0.5, 0.5])
        assert await m.send(StopLeg(ALL_LEGS), bcast=True) is None
        assert not any(leg.moving for leg in m.node.legs)
        # a broadcast PROTOCOL.md does not allow (START_LEG) is ignored
        assert await m.send_raw(raw_frame(bytes([0x02, 0xFF, 100, 0]), addr=0, ctl=0x50)) is None
        assert not any(leg.moving for leg in m.node.legs)
        assert m.node.stats.broadcasts == 2
        assert await m.send(Quit(), bcast=True) is None
        await asyncio.sleep(0.01)
        assert m.node.quit.is_set()

    with_slave(t)


def test_the_reply_waits_the_turnaround_after_the_request() -> None:
    async def t(m: SlavePair) -> None:
        loop = asyncio.get_running_loop()
        turnaround = m.node.turnaround
        assert turnaround == pytest.approx(1e-3)
        for msg in (ReqStatus(0), StopLeg(1)):
            t0 = loop.time()
            frame = await m.send(msg)
            assert frame is not None
            assert loop.time() - t0 >= turnaround
        t0 = loop.time()
        frame = await m.send_raw(raw_frame(bytes([0x42])))
        assert frame is not None
        assert isinstance(frame.message, Nak)
        assert loop.time() - t0 >= turnaround

    with_slave(t)


def test_a_six_leg_slave_serves_every_leg() -> None:
    async def t(m: SlavePair) -> None:
        assert len(m.node.legs) == 6
        assert await m.reply(StartLeg(ALL_LEGS, 100)) == Ack(Instruction.START_LEG)
        await asyncio.sleep(1.5)
        for leg in range(6):
            st = await m.status(leg)
            assert st.moving
            assert st.error == ErrorRecord.NONE
        assert await m.reply(ReqStatus(6)) == Nak(4, NakReason.NO_SUCH_LEG)

    with_slave(t, legs=6)


def test_nothing_is_sent_for_a_broadcast_even_when_its_leg_is_invalid() -> None:
    async def t(m: SlavePair) -> None:
        # DIRN for leg 0 as a broadcast: not an allowed broadcast, so silence
        assert await m.send_raw(raw_frame(bytes([0x06, 0, 0, 10]), addr=0, ctl=0x50)) is None
        assert m.node.legs[0].alpha == 0.0
        assert not math.isnan(m.node.legs[0].alpha)

    with_slave(t)


def test_status_line_says_what_was_served_and_what_each_leg_does() -> None:
    async def t(m: SlavePair) -> None:
        await m.reply(StartLeg(1, 100))
        await m.reply(ReqStatus(7))
        m.node.legs[0].errors.notify(ErrorCode.ANG_NO_CHG, 0, 1)
        assert m.node.status_line() == (
            "slave 2: 2 req, 0 retries, 1 NAK, 0 bcast | L0 via 0 stopped STOP | L1 via 0 moving"
        )

    with_slave(t)


legs_any = st.integers(0, 255)
requests = st.one_of(
    st.builds(MoveLeg, st.integers(0, 254), st.integers(0, 3), st.integers(0, 255)),
    st.builds(StartLeg, legs_any, st.integers(0, 255)),
    st.builds(StopLeg, legs_any),
    st.builds(ReqStatus, st.integers(0, 254)),
    st.builds(Dirn, legs_any, st.floats(-3.1416, 3.1416)),
)


def test_a_simulated_slave_counts_its_turnaround_at_the_lines_baud() -> None:
    async def main() -> None:
        desc = description.load()
        ours, _ = stream_pair()
        node, _ = simulated_slave(ours, desc, ADDR)
        assert node.turnaround == pytest.approx(1e-3)  # 115200: the 1 ms floor
        node, _ = simulated_slave(ours, desc, ADDR, baud=9600)  # hexotica slave --baud 9600
        assert node.turnaround == pytest.approx(3.6458e-3, abs=1e-7)

    run_virtual(main())


@settings(max_examples=40)
@given(st.lists(requests, max_size=25))
def test_any_sequence_of_valid_requests_gets_the_reply_its_instruction_calls_for(
    msgs: list[Message],
) -> None:
    async def main() -> None:
        ours, _ = stream_pair()
        node, _ = simulated_slave(ours, description.load(), ADDR)
        n = len(node.legs)
        for msg in msgs:
            reply = node.execute(msg)
            leg = msg.leg  # type: ignore[union-attr]
            if leg != ALL_LEGS and leg >= n:
                assert reply == Nak(int(msg.instruction), NakReason.NO_SUCH_LEG)
            elif isinstance(msg, ReqStatus):
                assert isinstance(reply, SndStatus)
                assert reply.leg == leg
                assert reply.moving == node.legs[leg].moving
            else:
                assert reply == Ack(Instruction(msg.instruction))
                targets = node.legs if leg == ALL_LEGS else [node.legs[leg]]
                if isinstance(msg, StopLeg):
                    assert not any(t.moving for t in targets)
                elif isinstance(msg, MoveLeg | StartLeg):
                    assert all(t.moving for t in targets)
                elif isinstance(msg, Dirn):
                    assert all(t.alpha == msg.alpha for t in targets)
        assert node.stats.requests == 0  # execute() alone does not touch the wire

    run_virtual(main())


@pytest.mark.pure_only
def test_a_dying_control_loop_latches_fatal_brakes_and_the_slave_keeps_answering() -> None:
    async def t(m: SlavePair) -> None:
        assert await m.reply(MoveLeg(0, 2, 100)) == Ack(Instruction.MOVE_LEG)
        await asyncio.sleep(0.2)
        assert m.node.legs[0].moving

        def boom() -> None:
            raise ZeroDivisionError("tick")

        m.node.legs[1].trajectory_tick = boom  # type: ignore[method-assign]
        await asyncio.sleep(0.05)
        assert isinstance(m.node.failure, ExceptionGroup)
        for leg in (0, 1):  # every leg of the slave: the loop drove them all
            st = await m.status(leg)
            assert st.error == ErrorRecord(
                ErrorCode.CTL_LOOP_FAILED, leg, 0xFF, Severity.FATAL, True
            )
            assert not st.moving
        assert all(j.braked for row in m.joints for j in row)
        assert await m.reply(MoveLeg(0, 1, 100)) == Nak(
            Instruction.MOVE_LEG, NakReason.FATAL_LATCHED
        )
        assert (await m.status(0)).error.severity == Severity.FATAL  # never cleared over the bus
        m.supervisor.allow_failure = True  # this one fails on purpose
        assert not m.serving.done()  # it answers on, so that the master learns of it
        assert await m.reply(Quit()) == Ack(Instruction.QUIT)
        with pytest.raises(SlaveFailed, match="slave 2: control loop failed: ZeroDivisionError"):
            await m.serving
        assert m.serving.exception() is not None

    with_slave(t)


def test_a_broken_stream_ends_the_node_with_its_error_and_brakes_the_legs() -> None:
    class Broken:
        def __init__(self) -> None:
            self.reads = 0

        async def read(self) -> bytes:
            self.reads += 1
            if self.reads > 1:
                raise ConnectionResetError("line gone")
            await asyncio.sleep(0.3)
            return b""

        async def write(self, data: bytes) -> None:
            pass

        async def close(self) -> None:
            pass

    async def main() -> None:
        node, joints = simulated_slave(Broken(), description.load(), ADDR)
        node.legs[0].start_stepping(100)
        with pytest.raises(ExceptionGroup) as info:
            await asyncio.wait_for(node.serve(), 2.0)
        assert info.group_contains(ConnectionResetError)
        assert all(j.braked for row in joints for j in row)
        assert not node.legs[0].moving
        assert node.handlers.trajectory.state.value == "stopped"

    run_virtual(main())


def test_a_status_that_says_the_same_is_one_message_and_one_that_says_more_is_another() -> None:
    async def main() -> None:
        ours, _ = stream_pair()
        node, _ = simulated_slave(ours, description.load(), ADDR)
        leg = node.legs[0]
        first, again = node.execute(ReqStatus(0)), node.execute(ReqStatus(0))
        assert first is again  # kept: nothing changed
        assert first == SndStatus(leg=0, via=leg.via_ndx, in_pos=leg.in_pos, moving=False,
                                  error=ErrorRecord.NONE)
        assert node.execute(ReqStatus(1)) != first  # another leg, another message
        node.execute(MoveLeg(0, 2, 50))
        moving = node.execute(ReqStatus(0))
        assert moving == SndStatus(leg=0, via=2, in_pos=False, moving=True, error=ErrorRecord.NONE)
        leg.errors.notify(ErrorCode.MTR_SPD_LTD, 0, 1)  # a WARNING: reported new once, then not
        new, old = node.execute(ReqStatus(0)), node.execute(ReqStatus(0))
        assert isinstance(new, SndStatus)
        assert isinstance(old, SndStatus)
        assert new.error.new
        assert new.error.num == ErrorCode.MTR_SPD_LTD
        assert not old.error.new
        assert old.error.num == ErrorCode.MTR_SPD_LTD
        ack = node.execute(MoveLeg(0, 3, 50))
        assert ack == Ack(Instruction.MOVE_LEG)
        assert node.execute(MoveLeg(0, 1, 50)) is ack  # one ACK per instruction serves
        assert node.execute(StopLeg(0)) == Ack(Instruction.STOP_LEG)

    run_virtual(main())


def test_the_slave_answers_every_request_as_the_reply_table_says() -> None:
    from hexotica.proto.replies import acknowledges

    async def t(pair: SlavePair) -> None:
        for message in (MoveLeg(0, 1, 50), StartLeg(0, 50), StopLeg(0), ReqStatus(1),
                        Dirn(ALL_LEGS, 0.25), Quit()):
            reply = pair.node.execute(message)
            assert acknowledges(message, reply), (message, reply)

    with_slave(t)
