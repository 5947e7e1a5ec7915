"""A BusMaster and real simulated slaves on one SimBus, on virtual time, with a sniffer."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

from hexotica.control import description
from hexotica.control.description import RobotDescription
from hexotica.devices import BusFaults, Drop, SimBus, SimJoint
from hexotica.node.bus_master import BusMaster
from hexotica.node.slave import SlaveNode, simulated_slave
from hexotica.proto import Decoder, Frame
from hexotica.runtime import run_virtual

BAUD = 115200
MARGIN = 0.002  # a small margin keeps the arithmetic in the tests readable


class Muted:
    """A slave's drop whose next ``mute`` writes are silenced on the line (its replies lost),
    and whose writes after those wait ``delays[i]`` seconds each first (replies late)."""

    def __init__(self, drop: Drop, bus: SimBus) -> None:
        self.drop = drop
        self.bus = bus
        self.mute = 0
        self.delays: list[float] = []
        #: how many bytes it actually sent onto the line vs had silenced
        self.silenced_writes = 0
        self.rx_time = -math.inf

    async def read(self) -> bytes:
        data = await self.drop.read()
        self.rx_time = self.drop.rx_time
        return data

    async def write(self, data: bytes) -> None:
        if self.mute > 0:
            self.mute -= 1
            self.silenced_writes += 1
            self.bus.silence(self.drop.name, True)
            try:
                await self.drop.write(data)
            finally:
                self.bus.silence(self.drop.name, False)
            return
        if self.delays:
            await asyncio.sleep(self.delays.pop(0))
        await self.drop.write(data)

    async def close(self) -> None:
        await self.drop.close()


@dataclass
class Line:
    """What the sniffer heard: (line time of the frame's last byte, frame)."""

    heard: list[tuple[float, Frame]] = field(default_factory=list)

    def requests(self, addr: int | None = None) -> list[tuple[float, Frame]]:
        return [(t, f) for t, f in self.heard if not f.reply and (addr is None or f.addr == addr)]

    def replies(self) -> list[tuple[float, Frame]]:
        return [(t, f) for t, f in self.heard if f.reply]


@dataclass
class Rig:
    desc: RobotDescription
    bus: SimBus
    master: BusMaster
    drop: Drop
    nodes: dict[int, SlaveNode]
    joints: dict[int, list[list[SimJoint]]]
    links: dict[int, Muted]
    line: Line
    tasks: dict[int, asyncio.Task[None]]

    def silence(self, addr: int, silent: bool = True) -> None:
        self.bus.silence(f"slave{addr}", silent)

    async def restart(self, addr: int, seed: int = 1) -> SlaveNode:
        """Crash slave ``addr`` and start a fresh one (it has forgotten everything)."""
        task = self.tasks[addr]
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        await self.links[addr].close()
        link = Muted(self.bus.attach(f"slave{addr}"), self.bus)
        node, joints = simulated_slave(link, self.desc, addr, seed=seed)
        self.nodes[addr], self.joints[addr], self.links[addr] = node, joints, link
        self.tasks[addr] = asyncio.create_task(node.serve())
        return node

    async def until(self, cond: Callable[[], bool], within: float, step: float = 0.01) -> bool:
        loop = asyncio.get_running_loop()
        end = loop.time() + within
        while loop.time() < end:
            if cond():
                return True
            await asyncio.sleep(step)
        return cond()


async def _sniff(drop: Drop, line: Line) -> None:
    decoder = Decoder()
    while True:
        data = await drop.read()
        for frame in decoder.feed(data):
            line.heard.append((drop.rx_time, frame))


def on_bus(
    test: Callable[[Rig], Awaitable[None]],
    *,
    echo: bool = False,
    margin: float = MARGIN,
    retries: int = 3,
    addresses: tuple[int, ...] = (1, 2, 3),
    faults: BusFaults | None = None,
    **master_kw: Any,
) -> None:
    """Run ``test`` on virtual time with slaves at ``addresses`` and a master on one SimBus."""

    async def main() -> None:
        desc = description.load()
        bus = SimBus(BAUD, echo=echo, faults=faults)
        nodes, joints, links, tasks = {}, {}, {}, {}
        for addr in addresses:
            link = Muted(bus.attach(f"slave{addr}"), bus)
            nodes[addr], joints[addr] = simulated_slave(link, desc, addr, seed=addr)
            links[addr] = link
        drop = bus.attach("master")
        master = BusMaster(drop, baud=BAUD, margin=margin, retries=retries, seq_start=0,
                           **master_kw)
        line = Line()
        sniffer = asyncio.create_task(_sniff(bus.attach("sniffer"), line))
        for addr, node in nodes.items():
            tasks[addr] = asyncio.create_task(node.serve())
        rig = Rig(desc, bus, master, drop, nodes, joints, links, line, tasks)
        try:
            async with master:
                await test(rig)
        finally:
            sniffer.cancel()
            for t in rig.tasks.values():
                t.cancel()
            await asyncio.gather(sniffer, *rig.tasks.values(), return_exceptions=True)
            bus.close()

    run_virtual(main())
