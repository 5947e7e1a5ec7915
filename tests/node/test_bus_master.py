import asyncio
import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hexotica.control.leg_info import NoAnswer
from hexotica.devices import BusFaults, LinkClosed, MemoryStream, stream_pair
from hexotica.node.bus_master import (
    DEFAULT_MARGIN,
    BusMaster,
    SlaveUnreachable,
)
from hexotica.proto import (
    ALL_LEGS,
    Ack,
    Decoder,
    Dirn,
    ErrorRecord,
    Frame,
    Instruction,
    LocalProtocolError,
    MoveLeg,
    Nak,
    NakReason,
    Quit,
    RemoteProtocolError,
    ReqStatus,
    Severity,
    SndStatus,
    StopLeg,
    encode,
)
from hexotica.proto.wire import MAX_REPLY_BYTES, turnaround_s
from hexotica.runtime import run_virtual
from tests.rigs import BAUD, MARGIN, BusRig, on_bus, slave_on_pair

BYTE = 10 / BAUD
TURNAROUND = 1e-3  # max(1 ms, 3.5 * 10 / 115200 = 0.30 ms)
EPS = 1e-9


def test_the_longest_reply_is_snd_status_at_19_bytes_whatever_it_holds() -> None:
    rng = random.Random(1)
    for _ in range(200):
        err = ErrorRecord(rng.randrange(256), rng.randrange(256), rng.randrange(256),
                          Severity(rng.randrange(4)), rng.random() < 0.5)
        msg = SndStatus(rng.randrange(255), rng.randrange(4), rng.random() < 0.5,
                        rng.random() < 0.5, err)
        frame = Frame(addr=rng.randrange(1, 256), seq=rng.randrange(256), message=msg, reply=True)
        assert len(encode(frame)) == MAX_REPLY_BYTES
    assert len(encode(Frame(addr=1, seq=0, message=Ack(Instruction.MOVE_LEG), reply=True))) < 19


def test_the_reply_window_at_115200_baud_is_wire_times_plus_turnaround_plus_margin() -> None:
    a, _ = stream_pair()
    m = BusMaster(a, baud=BAUD)
    assert m.turnaround == TURNAROUND == turnaround_s(BAUD)
    assert turnaround_s(9600) == pytest.approx(3.5 * 10 / 9600)
    assert m.margin == DEFAULT_MARGIN
    move = len(encode(Frame(addr=1, seq=0, message=MoveLeg(0, 1, 100))))
    assert move == 13
    # 13 + 19 bytes of 86.8 us, a 1 ms turnaround and the 20 ms margin: 23.78 ms
    assert m.reply_window(move) == pytest.approx(32 * BYTE + 1e-3 + 0.020, abs=1e-12)
    assert m.reply_window(move) == pytest.approx(0.0237778, abs=1e-6)
    assert m.quiet_gap == pytest.approx(19 * BYTE)


def test_a_silent_slave_gets_the_same_frame_four_times_on_exact_deadlines() -> None:
    async def t(rig: BusRig) -> None:
        loop = asyncio.get_running_loop()
        rig.silence(2)
        m = rig.master
        wire = encode(Frame(addr=2, seq=0, message=MoveLeg(0, 1, 100)))
        window = m.reply_window(len(wire))
        t0 = loop.time()
        with pytest.raises(SlaveUnreachable) as exc:
            await m.request(2, MoveLeg(0, 1, 100))
        assert (exc.value.address, exc.value.attempts) == (2, 4)
        assert isinstance(exc.value, NoAnswer)
        # it gives up exactly at the fourth deadline, the quiet gaps between
        assert loop.time() - t0 == pytest.approx(4 * window + 3 * m.quiet_gap, abs=EPS)
        copies = rig.line.requests(2)
        assert [f.seq for _, f in copies] == [0, 0, 0, 0]
        assert {f.message for _, f in copies} == {MoveLeg(0, 1, 100)}
        for k, (end, _) in enumerate(copies):
            start = t0 + k * (window + m.quiet_gap)
            assert end == pytest.approx(start + len(wire) * BYTE, abs=EPS)
        assert rig.nodes[2].stats.requests == 0
        st = m.stats
        assert (st.requests, st.retries, st.timeouts, st.unreachable) == (1, 3, 4, 1)
        assert st.slave(2).unreachable == 1
        assert not m.reachable(2)

    on_bus(t, give_up=0)  # the old policy: give up after one request's attempts


def test_a_lost_reply_is_retried_with_the_same_seq_and_the_slave_executes_once() -> None:
    async def t(rig: BusRig) -> None:
        rig.links[1].mute = 1  # the slave hears the request; its ACK never reaches the line
        reply = await rig.master.request(1, MoveLeg(1, 2, 80))
        assert reply == Ack(Instruction.MOVE_LEG)
        copies = rig.line.requests(1)
        assert len(copies) == 2
        assert copies[0][1] == copies[1][1]  # same seq, same message: a retry
        node = rig.nodes[1]
        assert (node.stats.requests, node.stats.executed, node.stats.retries) == (2, 1, 1)
        assert rig.links[1].silenced_writes == 1
        assert node.legs[1].moving
        assert (rig.master.stats.retries, rig.master.stats.timeouts) == (1, 1)
        # the next request takes the next seq
        await rig.master.request(1, ReqStatus(1))
        assert rig.line.requests(1)[-1][1].seq == 1

    on_bus(t)


def test_under_line_noise_retries_recover_and_every_move_executes_exactly_once() -> None:
    async def t(rig: BusRig) -> None:
        for i in range(40):
            reply = await rig.master.request(1 + i % 3, MoveLeg(i % 2, i % 4, 50))
            assert reply == Ack(Instruction.MOVE_LEG)
        st = rig.master.stats
        assert st.retries > 0
        assert st.replies == 40
        assert sum(n.stats.executed for n in rig.nodes.values()) == 40
        # some replies were lost after the slave had executed: those were served from the cache
        assert sum(n.stats.retries for n in rig.nodes.values()) > 0
        assert rig.bus.stats.dropped_bytes > 0

    on_bus(t, faults=BusFaults(drop=0.01))


def test_an_unreachable_slave_fails_fast_until_it_answers_again() -> None:
    async def t(rig: BusRig) -> None:
        loop = asyncio.get_running_loop()
        m = rig.master
        rig.silence(3)
        with pytest.raises(SlaveUnreachable) as first:
            await m.request(3, ReqStatus(0))
        assert first.value.attempts == 2  # retries=1
        assert m.unreachable == {3}
        # the mark costs the next request one attempt, not two
        t0 = loop.time()
        with pytest.raises(SlaveUnreachable) as second:
            await m.request(3, StopLeg(0))
        assert second.value.attempts == 1
        wire = len(encode(Frame(addr=3, seq=0, message=StopLeg(0))))
        # (after the quiet gap that follows the given-up request, on a quiet line)
        assert loop.time() - t0 == pytest.approx(m.quiet_gap + m.reply_window(wire), abs=EPS)
        assert await m.probe(3) is False
        # the other slaves are not affected
        assert isinstance(await m.request(1, ReqStatus(0)), SndStatus)
        rig.silence(3, False)
        assert await m.probe(3) is True
        assert m.reachable(3)
        assert m.stats.slave(3).unreachable == 3
        assert await m.request(3, MoveLeg(0, 3, 90)) == Ack(Instruction.MOVE_LEG)

    on_bus(t, retries=1, give_up=0)


def test_a_late_reply_to_the_last_copy_does_not_collide_with_the_next_request() -> None:
    async def t(rig: BusRig) -> None:
        m = rig.master
        # slave 3's answer to the first copy is lost; its cached answer to the retry (the last
        # copy) starts 1 ms before that copy's deadline and ends 1 ms after it (MARGIN 2 ms)
        rig.links[3].mute = 1
        rig.links[3].delays = [MARGIN + 1e-3]
        with pytest.raises(SlaveUnreachable) as exc:
            await m.request(3, ReqStatus(0))
        assert exc.value.attempts == 2
        # at once, to another slave: it must wait for that reply rather than talk over it
        assert isinstance(await m.request(1, ReqStatus(1)), SndStatus)
        assert rig.bus.stats.collisions == 0
        assert m.stats.slave(1).retries == 0
        late = [(t, f) for t, f in rig.line.replies() if f.addr == 3]
        assert len(late) == 1  # the late answer went out, whole
        (sent_next, _), = rig.line.requests(1)
        assert sent_next > late[0][0]

    on_bus(t, retries=1, give_up=0)


def test_garbage_on_the_line_does_not_extend_the_deadline() -> None:
    async def t(rig: BusRig) -> None:
        loop = asyncio.get_running_loop()
        m = rig.master
        rig.silence(1)
        noise = rig.bus.attach("noise")
        rng = random.Random(5)

        async def babble(every: float) -> None:
            while True:  # a few random bytes (some of them delimiters)
                await noise.write(bytes(rng.randrange(256) for _ in range(3)))
                await asyncio.sleep(every)

        task = asyncio.create_task(babble(0.0004))
        try:
            wire = len(encode(Frame(addr=1, seq=0, message=ReqStatus(0))))
            t0 = loop.time()
            with pytest.raises(SlaveUnreachable):
                await m.request(1, ReqStatus(0))
            window = m.reply_window(wire)
            # the line never goes quiet, so each gap runs to its cap, and the listening before
            # the retry to its own: bursts begun within a reply's time and a turnaround, each
            # waited to its end and a turnaround; deadlines stay put
            gap = 2 * (m.quiet_gap + m.turnaround)
            listening = m.quiet_gap + m.turnaround + m.wire_time(3) + m.turnaround
            took = loop.time() - t0
            assert 4 * window + 3 * gap - EPS <= took <= 4 * window + 3 * (gap + listening)
            assert m.decoder.stats.total_dropped > 0  # the master did hear the garbage
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
        # and with the slave back, garbage between frames does not lose them
        rig.silence(1, False)
        task = asyncio.create_task(babble(0.011))
        try:
            while not await m.probe(1):  # marked: one attempt each, until one gets through
                pass
            answered = 0
            for _ in range(10):
                try:
                    await m.request(1, ReqStatus(1))
                    answered += 1
                except SlaveUnreachable:
                    pass
            assert answered == 10
            assert m.stats.retries > 3  # collisions with the noise were retried
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)

    on_bus(t, give_up=0)


def test_own_echo_is_ignored_on_a_two_wire_line() -> None:
    async def t(rig: BusRig) -> None:
        m = rig.master
        assert await m.request(2, MoveLeg(0, 2, 100)) == Ack(Instruction.MOVE_LEG)
        await m.broadcast(StopLeg(ALL_LEGS))
        assert m.stats.not_replies == 2  # our request and our broadcast, heard back
        assert m.stats.retries == 0

    on_bus(t, echo=True)


def test_a_broadcast_waits_out_its_wire_time_and_reaches_every_slave() -> None:
    async def t(rig: BusRig) -> None:
        loop = asyncio.get_running_loop()
        m = rig.master
        for addr in (1, 2, 3):
            await m.request(addr, MoveLeg(0, 1, 50))
        t0 = loop.time()
        await m.broadcast(StopLeg(ALL_LEGS))
        wire = len(encode(Frame(addr=0, seq=0, message=StopLeg(ALL_LEGS), broadcast=True)))
        assert loop.time() - t0 == pytest.approx(wire * BYTE + TURNAROUND, abs=EPS)
        assert not any(leg.moving for n in rig.nodes.values() for leg in n.legs)
        await m.broadcast(Dirn(ALL_LEGS, 0.5))
        assert all(leg.alpha == 0.5 for n in rig.nodes.values() for leg in n.legs)
        with pytest.raises(LocalProtocolError):
            await m.broadcast(MoveLeg(0, 1, 50))
        await m.broadcast(Quit())
        assert all(n.quit.is_set() for n in rig.nodes.values())
        assert rig.bus.stats.collisions == 0
        assert m.stats.broadcasts == 3

    on_bus(t)


def test_a_request_cancelled_in_flight_lets_its_reply_pass_before_the_next_frame() -> None:
    async def t(rig: BusRig) -> None:
        m = rig.master
        await m.request(1, MoveLeg(0, 1, 50))
        pending = asyncio.create_task(m.request(2, ReqStatus(0)))
        await asyncio.sleep(0.0015)  # the request is on the line; the reply not yet
        pending.cancel()
        with pytest.raises(asyncio.CancelledError):
            await pending
        await m.broadcast(StopLeg(ALL_LEGS))  # Ctrl-C's emergency stop
        assert rig.bus.stats.collisions == 0
        assert not rig.nodes[1].legs[0].moving
        (reply_end, _), = rig.line.replies()[1:]
        (bcast_end, _), = [(t, f) for t, f in rig.line.heard if f.broadcast]
        bcast_len = len(encode(Frame(addr=0, seq=0, message=StopLeg(ALL_LEGS), broadcast=True)))
        # it went out a turnaround after the reply's last byte
        assert bcast_end - bcast_len * BYTE == pytest.approx(reply_end + TURNAROUND, abs=EPS)
        assert m.stats.stray_replies == 0
        assert isinstance(await m.request(2, ReqStatus(1)), SndStatus)

    on_bus(t)


def test_a_nak_is_returned_as_the_answer() -> None:
    async def t(rig: BusRig) -> None:
        m = rig.master
        reply = await m.request(1, MoveLeg(5, 1, 50))
        assert reply == Nak(Instruction.MOVE_LEG, NakReason.NO_SUCH_LEG)
        assert (m.stats.naks, m.stats.slave(1).naks, m.stats.retries) == (1, 1, 0)

    on_bus(t)


def test_stats_count_per_slave_and_time_round_trips() -> None:
    async def t(rig: BusRig) -> None:
        m = rig.master
        for addr in (1, 2, 3):
            for leg in (0, 1):
                await m.request(addr, ReqStatus(leg))
        assert m.stats.requests == m.stats.replies == 6
        assert all(m.stats.slave(a).requests == 2 for a in (1, 2, 3))
        # a status round trip: request wire + turnaround + reply wire, nothing else on SimBus
        status = len(encode(Frame(addr=1, seq=0, message=ReqStatus(0))))
        rtt = status * BYTE + TURNAROUND + MAX_REPLY_BYTES * BYTE
        assert m.stats.rtt(50) == pytest.approx(rtt, abs=1e-6)
        assert m.stats.rtt(99) == pytest.approx(rtt, abs=1e-6)
        summary = m.stats.summary()
        assert summary["requests"] == 6
        assert summary["rtt_p50_s"] == pytest.approx(rtt, abs=1e-6)

    on_bus(t)


# -- over an in-memory pair, with a scripted slave ------------------------------------------


class Scripted:
    """The far end of a stream_pair, answering each request with what a script says."""

    def __init__(self, end: MemoryStream) -> None:
        self.end = end
        self.decoder = Decoder()
        self.got: list[tuple[float, Frame]] = []

    async def next_request(self) -> Frame:
        loop = asyncio.get_running_loop()
        while True:
            for f in self.decoder.feed(await self.end.read()):
                self.got.append((loop.time(), f))
                return f


def on_pair(test: object, **kw: object) -> None:
    async def main() -> None:
        a, b = stream_pair()
        master = BusMaster(a, baud=BAUD, margin=MARGIN, seq_start=7, **kw)  # type: ignore[arg-type]
        async with master:
            await test(master, Scripted(b))  # type: ignore[operator]

    run_virtual(main())


def test_replies_for_another_addr_or_seq_and_frames_without_rsp_are_ignored() -> None:
    async def t(m: BusMaster, s: Scripted) -> None:
        async def slave() -> None:
            f = await s.next_request()
            assert f.seq == 7
            await s.end.write(encode(f))  # the echo: no RSP
            ack = Ack(Instruction.MOVE_LEG)
            await s.end.write(encode(Frame(addr=4, seq=f.seq, message=ack, reply=True)))
            await s.end.write(encode(Frame(addr=f.addr, seq=6, message=ack, reply=True)))
            await s.end.write(b"\x00\x05garbage\x00")
            await s.end.write(encode(Frame(addr=f.addr, seq=f.seq, message=ack, reply=True)))

        task = asyncio.create_task(slave())
        assert await m.request(3, MoveLeg(0, 0, 10)) == Ack(Instruction.MOVE_LEG)
        await task
        assert (m.stats.not_replies, m.stats.stray_replies, m.stats.retries) == (1, 2, 0)

    on_pair(t)


def test_a_late_reply_heard_during_the_quiet_gap_is_the_answer() -> None:
    async def t(m: BusMaster, s: Scripted) -> None:
        loop = asyncio.get_running_loop()
        wire = len(encode(Frame(addr=3, seq=7, message=ReqStatus(0))))
        window = m.reply_window(wire)

        async def slave() -> None:
            f = await s.next_request()
            # answer the first copy just after its deadline: during the quiet gap
            await asyncio.sleep(window + m.quiet_gap / 2)
            status = SndStatus(0, 0, False, False, ErrorRecord.NONE)
            await s.end.write(encode(Frame(addr=3, seq=f.seq, message=status, reply=True)))

        t0 = loop.time()
        task = asyncio.create_task(slave())
        reply = await m.request(3, ReqStatus(0))
        await task
        assert isinstance(reply, SndStatus)
        # the late reply, heard during the quiet gap, is the answer: no retry is sent
        assert m.stats.timeouts == 1
        assert m.stats.retries == 0
        assert loop.time() - t0 == pytest.approx(window + m.quiet_gap / 2, abs=EPS)
        assert len(s.got) == 1  # the slave heard one copy

    on_pair(t)


def test_after_a_late_answer_to_the_first_copy_the_next_frame_waits_for_the_retrys() -> None:
    async def t(m: BusMaster, s: Scripted) -> None:
        loop = asyncio.get_running_loop()
        wire = len(encode(Frame(addr=3, seq=7, message=MoveLeg(0, 1, 50))))
        window = m.reply_window(wire)
        ack = Ack(Instruction.MOVE_LEG)
        t0 = loop.time()
        answered: list[float] = []

        async def slave() -> None:
            f = await s.next_request()
            await asyncio.sleep(window + m.quiet_gap + 0.0003 - (loop.time() - t0))
            await s.end.write(encode(Frame(addr=3, seq=f.seq, message=ack, reply=True)))
            await s.next_request()  # the retry, sent 0.3 ms before that late answer
            await asyncio.sleep(TURNAROUND)
            answered.append(loop.time())
            await s.end.write(encode(Frame(addr=3, seq=f.seq, message=ack, reply=True)))
            await s.next_request()  # what the master sends next

        task = asyncio.create_task(slave())
        assert await m.request(3, MoveLeg(0, 1, 50)) == ack
        assert loop.time() - t0 == pytest.approx(window + m.quiet_gap + 0.0003, abs=EPS)
        await m.broadcast(StopLeg(ALL_LEGS))
        await task
        (sent_next, frame), = s.got[2:]
        assert frame.broadcast
        assert sent_next == pytest.approx(answered[0] + TURNAROUND, abs=EPS)
        assert (m.stats.duplicates_expected, m.stats.stray_replies) == (1, 0)

    on_pair(t)


def test_a_reply_that_does_not_answer_the_request_is_a_remote_protocol_error() -> None:
    async def t(m: BusMaster, s: Scripted) -> None:
        async def slave() -> None:
            f = await s.next_request()
            wrong = Ack(Instruction.STOP_LEG)
            await s.end.write(encode(Frame(addr=f.addr, seq=f.seq, message=wrong, reply=True)))

        task = asyncio.create_task(slave())
        with pytest.raises(RemoteProtocolError, match="slave 9 answered"):
            await m.request(9, MoveLeg(0, 0, 10))
        await task

    on_pair(t)


def test_a_closed_link_fails_the_request_instead_of_timing_out() -> None:
    async def t(m: BusMaster, s: Scripted) -> None:
        async def slave() -> None:
            await s.next_request()
            await s.end.close()

        task = asyncio.create_task(slave())
        with pytest.raises(LinkClosed):
            await m.request(1, ReqStatus(0))
        await task
        assert m.stats.timeouts == 0

    on_pair(t)


@pytest.mark.parametrize(
    "kw",
    [
        {"margin": float("nan")},
        {"margin": float("inf")},
        {"margin": -0.001},
        {"turnaround": float("nan")},
        {"turnaround": float("inf")},
        {"baud": float("inf")},
        {"baud": float("nan")},
        {"retries": -1},
    ],
)
def test_non_finite_or_negative_timing_parameters_are_refused(kw: dict[str, float]) -> None:
    # a NaN or infinite margin made a deadline that never came: the request hung forever
    args: dict[str, float] = {"baud": BAUD, **kw}
    with pytest.raises(ValueError, match="must"):
        BusMaster(MemoryStream("m"), **args)  # type: ignore[arg-type]


def test_seq_numbers_are_per_slave_and_wrap() -> None:
    async def t(m: BusMaster, s: Scripted) -> None:
        async def slave() -> None:
            while True:
                f = await s.next_request()
                ack = Ack(Instruction.STOP_LEG)
                await s.end.write(encode(Frame(addr=f.addr, seq=f.seq, message=ack, reply=True)))

        task = asyncio.create_task(slave())
        for _ in range(250):
            await m.request(1, StopLeg(0))
        await m.request(2, StopLeg(0))
        await m.request(1, StopLeg(0))
        task.cancel()
        seqs = [(f.addr, f.seq) for _, f in s.got]
        assert seqs[0] == (1, 7)
        assert seqs[249] == (1, (7 + 249) % 256)
        assert seqs[250] == (2, 7)  # slave 2's first request: its own counter
        assert seqs[251] == (1, (7 + 250) % 256)

    on_pair(t)


def test_a_real_slave_over_an_in_memory_pair_answers_after_its_turnaround() -> None:
    async def main() -> None:
        loop = asyncio.get_running_loop()
        async with (
            slave_on_pair(2) as (a, node, _, serving),
            BusMaster(a, baud=BAUD, margin=MARGIN, seq_start=200) as m,
        ):
            t0 = loop.time()
            assert await m.request(2, MoveLeg(1, 0, 100)) == Ack(Instruction.MOVE_LEG)
            # a pair has no wire time: the round trip is the slave's turnaround
            assert loop.time() - t0 == pytest.approx(node.turnaround, abs=EPS)
            status = await m.request(2, ReqStatus(1))
            assert isinstance(status, SndStatus)
            assert status.moving
            assert status.via == 0
            assert await m.request(2, ReqStatus(4)) == Nak(
                Instruction.REQ_STATUS, NakReason.NO_SUCH_LEG)
            await m.broadcast(Quit())
            await asyncio.wait_for(serving.tasks[2], 1.0)
            assert m.stats.retries == 0

    run_virtual(main())


class Lossy:
    """A slave's end of a pair that loses whole requests or replies as a script says."""

    def __init__(self, inner: MemoryStream, script: list[str]) -> None:
        self.inner = inner
        self.script = list(script)
        self.fate = "ok"

    async def read(self) -> bytes:
        while True:
            data = await self.inner.read()  # one copy of the request per read: they are spaced
            self.fate = self.script.pop(0) if self.script else "ok"
            if self.fate != "lost request":
                return data

    async def write(self, data: bytes) -> None:
        if self.fate != "lost reply":
            await self.inner.write(data)

    async def close(self) -> None:
        await self.inner.close()


@given(st.lists(st.sampled_from(["ok", "lost request", "lost reply"]), max_size=6))
def test_any_pattern_of_losses_ends_in_one_execution_or_unreachable(script: list[str]) -> None:
    # the old policy (give_up=0): four attempts, then unreachable
    async def main() -> None:
        fates = (script + ["ok"] * 4)[:4]
        async with (
            slave_on_pair(1, wrap=lambda end: Lossy(end, script)) as (a, node, _, _),
            BusMaster(a, baud=BAUD, margin=MARGIN, seq_start=0, give_up=0) as m,
        ):
            if "ok" in fates:
                reply = await m.request(1, MoveLeg(0, 2, 100))
                assert reply == Ack(Instruction.MOVE_LEG)
                assert m.stats.retries == fates.index("ok")
            else:
                with pytest.raises(SlaveUnreachable):
                    await m.request(1, MoveLeg(0, 2, 100))
                assert m.stats.retries == 3
            tried = fates[: m.stats.retries + 1]
            executed = any(f != "lost request" for f in tried)
            assert node.stats.executed == int(executed)
            assert node.legs[0].moving is executed

    run_virtual(main())


@pytest.mark.parametrize("callbacks", [True, False])
def test_on_a_bus_drop_closing_the_drop_fails_the_request_in_flight(
    callbacks: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(BusMaster, "callback_reads", callbacks)

    async def t(rig: BusRig) -> None:
        rig.silence(1)  # no answer: the request waits out its reply window
        loop = asyncio.get_running_loop()
        closing = loop.create_task(asyncio.sleep(0.002))
        closing.add_done_callback(lambda _: loop.create_task(rig.drop.close()))
        t0 = loop.time()
        with pytest.raises(LinkClosed):
            await rig.master.request(1, ReqStatus(0))
        assert loop.time() - t0 == pytest.approx(0.002)  # at the close, not at a deadline
        assert rig.master.stats.timeouts == 0

    on_bus(t)


@pytest.mark.pure_only
@pytest.mark.parametrize("callbacks", [True, False])
def test_on_a_bus_drop_the_master_reads_by_callbacks_not_by_a_reading_task(
    callbacks: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(BusMaster, "callback_reads", callbacks)
    reads: list[int] = []

    async def t(rig: BusRig) -> None:
        read = rig.drop.read

        async def counted() -> bytes:
            reads.append(1)
            return await read()

        monkeypatch.setattr(rig.drop, "read", counted)
        for _ in range(3):
            assert isinstance(await rig.master.request(1, ReqStatus(0)), SndStatus)
        assert rig.master.last_rx > 0

    on_bus(t)
    assert (len(reads) == 0) if callbacks else (len(reads) >= 3)
