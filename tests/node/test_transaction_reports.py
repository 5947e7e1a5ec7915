"""The bus master reports each transaction itself: exact attempts, the round trip from the first
write to the reply, and the wait for the line apart."""

import asyncio
import math

import pytest

from hexotica.node.bus_master import SlaveUnreachable
from hexotica.node.telemetry import Transaction
from hexotica.proto import ALL_LEGS, Frame, MoveLeg, ReqStatus, StopLeg, encode
from hexotica.proto.wire import MAX_REPLY_BYTES
from tests.rigs import MARGIN, BusRig, on_bus

EPS = 1e-9


def _listen(rig: BusRig) -> list[Transaction]:
    seen: list[Transaction] = []
    rig.master.add_listener(seen.append)
    return seen


def test_a_retried_transaction_reports_its_copies_and_the_round_trip_from_the_first_write() -> None:
    async def t(rig: BusRig) -> None:
        seen = _listen(rig)
        m = rig.master
        rig.links[1].mute = 1  # the first ACK never reaches the line: one retry
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        reply = await m.request(1, MoveLeg(1, 2, 80))
        took = loop.time() - t0
        (tr,) = seen
        assert (tr.addr, tr.request, tr.reply, tr.attempts) == (1, MoveLeg(1, 2, 80), reply, 2)
        assert tr.t == t0
        assert tr.wait == 0.0  # the line was free
        assert tr.rtt == pytest.approx(took, abs=EPS)
        assert tr.rtt == m.stats.rtt(100)  # the same figure as the stats'
        move = len(encode(Frame(addr=1, seq=0, message=MoveLeg(1, 2, 80))))
        assert tr.rtt > m.reply_window(move) + m.quiet_gap  # a deadline, a gap, then the retry

    on_bus(t)


def test_the_wait_for_the_line_is_not_part_of_the_round_trip() -> None:
    async def t(rig: BusRig) -> None:
        seen = _listen(rig)
        m = rig.master
        await asyncio.gather(m.request(1, ReqStatus(0)), m.request(2, ReqStatus(0)))
        first, second = sorted(seen, key=lambda tr: tr.wait)
        status = len(encode(Frame(addr=1, seq=0, message=ReqStatus(0))))
        exchange = m.timing.exchange(status, MAX_REPLY_BYTES)
        for tr in (first, second):
            assert tr.attempts == 1
            assert tr.rtt == pytest.approx(exchange, abs=1e-6)
        assert first.wait == 0.0
        # the second request waited for the first transaction on the line (and a turnaround)
        assert second.wait >= exchange - 1e-6
        assert second.t == first.t

    on_bus(t)


def test_an_unanswered_request_reports_every_copy_and_no_round_trip() -> None:
    async def t(rig: BusRig) -> None:
        seen = _listen(rig)
        rig.silence(3)
        with pytest.raises(SlaveUnreachable):
            await rig.master.request(3, ReqStatus(0))
        (tr,) = seen
        assert tr.reply is None
        assert tr.attempts == 1 + rig.master.retries == len(rig.line.requests(3))
        assert math.isnan(tr.rtt)

    on_bus(t, give_up=0)


def test_broadcasts_and_each_emergency_copy_are_reported() -> None:
    async def t(rig: BusRig) -> None:
        seen = _listen(rig)
        await rig.master.broadcast(StopLeg(ALL_LEGS))
        copies = await rig.master.emergency_stop(copies=3)
        assert copies == 3
        assert [(tr.addr, tr.request, tr.reply, tr.attempts) for tr in seen] == \
            [(0, StopLeg(ALL_LEGS), None, 1)] * 4
        assert all(math.isnan(tr.rtt) for tr in seen)

    on_bus(t)


def test_a_removed_listener_hears_no_more() -> None:
    async def t(rig: BusRig) -> None:
        seen: list[Transaction] = []
        remove = rig.master.add_listener(seen.append)
        await rig.master.request(1, ReqStatus(0))
        remove()
        remove()  # idempotent
        await rig.master.request(1, ReqStatus(1))
        assert [tr.request for tr in seen] == [ReqStatus(0)]

    on_bus(t, margin=MARGIN)
