"""Three slaves and a master on one simulated RS-485 line, on virtual time."""

import asyncio

from hexotica.proto import (
    ALL_LEGS,
    Ack,
    Frame,
    Instruction,
    MoveLeg,
    Quit,
    ReqStatus,
    SndStatus,
    StopLeg,
    encode,
)
from tests.rigs import BusRig, on_bus


def test_only_the_addressed_slave_answers_and_nothing_collides() -> None:
    async def t(rig: BusRig) -> None:
        m = rig.raw_master()
        for addr in (1, 2, 3):
            for leg in (0, 1):
                replies = await m.transact(addr, ReqStatus(leg))
                assert len(replies) == 1
                (r,) = replies
                assert (r.addr, r.reply, r.seq) == (addr, True, m.seq)
                assert isinstance(r.message, SndStatus)
                assert r.message.leg == leg
        replies = await m.transact(2, MoveLeg(1, 3, 100))
        assert [f.message for f in replies] == [Ack(Instruction.MOVE_LEG)]
        assert rig.nodes[2].legs[1].moving
        assert not any(leg.moving for a in (1, 3) for leg in rig.nodes[a].legs)
        assert rig.bus.stats.collisions == 0
        for addr in (1, 3):
            # the five requests for the others, and the five replies the others sent
            assert rig.nodes[addr].stats.ignored == 10
            assert rig.nodes[addr].stats.requests == 2

    on_bus(t)


def test_a_reply_starts_a_turnaround_after_the_requests_last_byte() -> None:
    async def t(rig: BusRig) -> None:
        m = rig.raw_master()
        loop = asyncio.get_running_loop()
        wire = encode(Frame(addr=1, seq=200, message=ReqStatus(0)))
        t0 = loop.time()
        await m.stream.write(wire)
        await asyncio.sleep(0.02)
        ((when, reply),) = m.heard
        request_end = t0 + len(wire) * rig.bus.byte_time
        reply_len = len(encode(reply))
        # the reply's last byte lands after request + turnaround + the reply's own wire time
        turnaround = rig.nodes[1].turnaround
        assert when >= request_end + turnaround + reply_len * rig.bus.byte_time - 1e-9
        assert when <= request_end + turnaround + reply_len * rig.bus.byte_time + 1e-3

    on_bus(t)


def test_broadcast_stop_and_quit_reach_every_slave_and_get_no_reply() -> None:
    async def t(rig: BusRig) -> None:
        m = rig.raw_master()
        for addr in (1, 2, 3):
            await m.transact(addr, MoveLeg(0, 1, 50))
        assert await m.transact(0, StopLeg(ALL_LEGS), bcast=True) == []
        assert not any(leg.moving for n in rig.nodes.values() for leg in n.legs)
        assert await m.transact(0, Quit(), bcast=True) == []
        assert all(n.quit.is_set() for n in rig.nodes.values())
        assert rig.bus.stats.collisions == 0

    on_bus(t)
