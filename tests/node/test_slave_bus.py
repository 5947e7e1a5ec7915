"""Three slaves and a master on one simulated RS-485 line, on virtual time."""

import asyncio
from collections.abc import Awaitable, Callable

from hexotica.control import description
from hexotica.devices import Drop, SimBus
from hexotica.node.slave import SlaveNode, simulated_slave
from hexotica.proto import (
    ALL_LEGS,
    Ack,
    Decoder,
    Frame,
    Instruction,
    Message,
    MoveLeg,
    Quit,
    ReqStatus,
    SndStatus,
    StopLeg,
    encode,
)
from hexotica.runtime import run_virtual

BAUD = 115200


class BusMaster:
    def __init__(self, bus: SimBus, drop: Drop, nodes: dict[int, SlaveNode]) -> None:
        self.bus = bus
        self.drop = drop
        self.nodes = nodes
        self.decoder = Decoder()
        self.heard: list[tuple[float, Frame]] = []
        self.seq = 0

    async def reader(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            for f in self.decoder.feed(await self.drop.read()):
                self.heard.append((loop.time(), f))

    async def transact(self, addr: int, message: Message, *, bcast: bool = False) -> list[Frame]:
        """Send one request; every reply heard within 20 ms (PROTOCOL.md: at most one)."""
        self.seq = (self.seq + 1) % 256
        frame = Frame(addr=0 if bcast else addr, seq=self.seq, message=message, broadcast=bcast)
        start = len(self.heard)
        await self.drop.write(encode(frame))
        await asyncio.sleep(0.02)
        return [f for _, f in self.heard[start:]]


def on_bus(test: Callable[[BusMaster], Awaitable[None]]) -> None:
    async def main() -> None:
        desc = description.load()
        bus = SimBus(BAUD)
        nodes = {}
        for spec in desc.slaves:
            node, _ = simulated_slave(bus.attach(f"slave{spec.address}"), desc, spec.address)
            nodes[spec.address] = node
        master = BusMaster(bus, bus.attach("master"), nodes)
        tasks = [asyncio.create_task(n.serve()) for n in nodes.values()]
        reader = asyncio.create_task(master.reader())
        try:
            await test(master)
        finally:
            reader.cancel()
            for t in tasks:
                t.cancel()
            await asyncio.gather(reader, *tasks, return_exceptions=True)

    run_virtual(main())


def test_only_the_addressed_slave_answers_and_nothing_collides() -> None:
    async def t(m: BusMaster) -> None:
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
        assert m.nodes[2].legs[1].moving
        assert not any(leg.moving for a in (1, 3) for leg in m.nodes[a].legs)
        assert m.bus.stats.collisions == 0
        for addr in (1, 3):
            # the five requests for the others, and the five replies the others sent
            assert m.nodes[addr].stats.ignored == 10
            assert m.nodes[addr].stats.requests == 2

    on_bus(t)


def test_a_reply_starts_a_turnaround_after_the_requests_last_byte() -> None:
    async def t(m: BusMaster) -> None:
        loop = asyncio.get_running_loop()
        wire = encode(Frame(addr=1, seq=200, message=ReqStatus(0)))
        t0 = loop.time()
        await m.drop.write(wire)
        await asyncio.sleep(0.02)
        ((when, reply),) = m.heard
        request_end = t0 + len(wire) * m.bus.byte_time
        reply_len = len(encode(reply))
        # the reply's last byte lands after request + turnaround + the reply's own wire time
        turnaround = m.nodes[1].turnaround
        assert when >= request_end + turnaround + reply_len * m.bus.byte_time - 1e-9
        assert when <= request_end + turnaround + reply_len * m.bus.byte_time + 1e-3

    on_bus(t)


def test_broadcast_stop_and_quit_reach_every_slave_and_get_no_reply() -> None:
    async def t(m: BusMaster) -> None:
        for addr in (1, 2, 3):
            await m.transact(addr, MoveLeg(0, 1, 50))
        assert await m.transact(0, StopLeg(ALL_LEGS), bcast=True) == []
        assert not any(leg.moving for n in m.nodes.values() for leg in n.legs)
        assert await m.transact(0, Quit(), bcast=True) == []
        assert all(n.quit.is_set() for n in m.nodes.values())
        assert m.bus.stats.collisions == 0

    on_bus(t)
