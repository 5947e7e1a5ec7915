"""The test rigs: simulated legs, slaves and masters on virtual time, built one way.

Three sizes, each a function that runs a test coroutine (or, for legs alone, builds them on the
running loop):

- :func:`make_legs` -> :class:`LegRig`: one slave's legs and handlers on simulated joints, no
  node, no bus (LEG.LIB and its handlers);
- :func:`slave_on_pair`: one :class:`~hexotica.node.slave.SlaveNode` on an in-memory stream
  pair (for a master of the test's own on the other end); :func:`with_slave` ->
  :class:`SlavePair` adds a :class:`RawMaster` that speaks frames to it (the slave side of
  PROTOCOL.md, byte for byte);
- :func:`on_bus` -> :class:`BusRig`: slaves at several addresses on one
  :class:`~hexotica.devices.SimBus`, the library's :class:`~hexotica.node.bus_master.BusMaster`
  on drop ``master``, a sniffer (:class:`Line`), and each slave's drop wrapped in :class:`Muted`
  so that a test can lose or delay its replies; :meth:`BusRig.raw_master` adds a frame-level
  master on a drop of its own.

Every slave the rigs start is supervised (:class:`Serving`): when the test ends its tasks are
cancelled, and a slave that had failed on its own fails the test, unless the test said it
expected that (``allow_failure``).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator, Awaitable, Callable, Iterable
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from typing import Any

from hexotica.control import description
from hexotica.control.description import RobotDescription
from hexotica.control.handlers import LegHandlers
from hexotica.control.kinematics import forward
from hexotica.control.leg import Leg
from hexotica.control.simulated import simulated_backend
from hexotica.devices import (
    BusFaults,
    ByteStream,
    Drop,
    MemoryStream,
    SimBus,
    SimJoint,
    stream_pair,
)
from hexotica.node.bus_master import BusMaster
from hexotica.node.slave import SlaveNode, simulated_slave
from hexotica.proto import Decoder, Frame, Message, ReqStatus, SndStatus, encode
from hexotica.runtime import run_virtual

Vec3 = tuple[float, float, float]

BAUD = 115200
#: a small reply margin keeps the arithmetic in the tests readable
MARGIN = 0.002
#: virtual seconds of silence that count as "no reply" for a RawMaster
QUIET = 0.05


async def until(cond: Callable[[], bool], within: float, step: float = 0.01) -> float:
    """Virtual seconds until ``cond()`` holds (checked every ``step``), or inf."""
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    while loop.time() - t0 < within:
        if cond():
            return loop.time() - t0
        await asyncio.sleep(step)
    return math.inf


def foot(desc: RobotDescription, joints: list[SimJoint]) -> Vec3:
    """Where a foot really is: the plant's angles, no pot in between."""
    p = forward(desc.leg.geometry, [j.angle for j in joints])
    return (float(p[0]), float(p[1]), float(p[2]))


# -- legs alone ---------------------------------------------------------------------------------


@dataclass
class LegRig:
    desc: RobotDescription
    legs: list[Leg]
    joints: list[list[SimJoint]]
    handlers: LegHandlers

    def true_foot(self, leg: int) -> Vec3:
        return foot(self.desc, self.joints[leg])

    async def until(self, cond: Callable[[], bool], within: float, step: float = 0.01) -> float:
        return await until(cond, within, step)


def make_legs(
    n_legs: int = 2, address: int = 1, desc: RobotDescription | None = None, seed: int = 0
) -> LegRig:
    """Legs and handlers on the running loop's clock; the handlers are not started."""
    loop = asyncio.get_running_loop()
    desc = desc or description.load()
    backend, joints = simulated_backend(desc, n_legs, loop.time, seed)
    ids = description.leg_ids_for(desc, address, n_legs)
    legs = [Leg(i, ids[i], desc, backend, loop.time) for i in range(n_legs)]
    handlers = LegHandlers(legs, desc.control.trajectory_hz, desc.control.pd_hz)
    return LegRig(desc, legs, joints, handlers)


# -- supervision of the slaves a rig starts -----------------------------------------------------


class Serving:
    """The ``serve()`` tasks of a rig's slaves, by address; :meth:`close` ends them and fails
    if one had failed on its own (see the module docstring)."""

    def __init__(self) -> None:
        self.tasks: dict[int, asyncio.Task[None]] = {}
        #: a test that makes a slave fail on purpose sets this
        self.allow_failure = False

    def start(self, node: SlaveNode) -> asyncio.Task[None]:
        task = asyncio.create_task(node.serve(), name=f"slave {node.address}")
        self.tasks[node.address] = task
        return task

    async def end(self, address: int) -> None:
        """Cancel one slave (a crash, as far as the line can tell) and wait for it."""
        task = self.tasks.pop(address)
        task.cancel()
        await _settle([task], self.allow_failure)

    async def close(self) -> None:
        tasks = list(self.tasks.values())
        self.tasks.clear()
        for t in tasks:
            t.cancel()
        await _settle(tasks, self.allow_failure)


async def _settle(tasks: Iterable[asyncio.Task[Any]], allow_failure: bool = False) -> None:
    """Wait for (cancelled) ``tasks``; raise what any of them had failed with on its own."""
    done = list(tasks)
    if done:
        await asyncio.wait(done)
    errors = [e for t in done if not t.cancelled() and isinstance(e := t.exception(), Exception)]
    if errors and not allow_failure:
        raise ExceptionGroup("a task of the test rig failed", errors)


# -- frames by hand -----------------------------------------------------------------------------


class RawMaster:
    """A master that speaks frames by hand over ``stream`` (no BusMaster: no retries, no
    deadlines), for tests of what the slaves put on the line. ``addr`` is the default target.
    Every frame it reads is kept in :attr:`heard` with the loop time, and queued for
    :meth:`send`."""

    def __init__(self, stream: ByteStream, addr: int = 1) -> None:
        self.stream = stream
        self.addr = addr
        self.decoder = Decoder()
        self.frames: asyncio.Queue[Frame] = asyncio.Queue()
        self.heard: list[tuple[float, Frame]] = []
        self.wire: list[bytes] = []  # raw chunks as read
        self.seq = 0

    async def reader(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            data = await self.stream.read()
            self.wire.append(data)
            for f in self.decoder.feed(data):
                self.heard.append((loop.time(), f))
                self.frames.put_nowait(f)

    def next_seq(self) -> int:
        self.seq = (self.seq + 1) % 256
        return self.seq

    async def send_raw(self, data: bytes) -> Frame | None:
        """Write ``data``; the next frame heard (within :data:`QUIET`), or None."""
        await self.stream.write(data)
        try:
            return await asyncio.wait_for(self.frames.get(), QUIET)
        except TimeoutError:
            return None

    async def send(
        self, message: Message, *, addr: int | None = None, seq: int | None = None,
        bcast: bool = False,
    ) -> Frame | None:
        """One request (a new seq unless given); the first frame heard back, or None."""
        seq = self.next_seq() if seq is None else seq
        target = self.addr if addr is None else addr
        frame = Frame(addr=0 if bcast else target, seq=seq, message=message, broadcast=bcast)
        return await self.send_raw(encode(frame))

    async def reply(self, message: Message, *, addr: int | None = None, **kw: Any) -> Message:
        """The reply's message; fails the test if none came or it is not from the target."""
        frame = await self.send(message, addr=addr, **kw)
        assert frame is not None, f"no reply to {message}"
        assert frame.reply
        assert frame.addr == (self.addr if addr is None else addr)
        return frame.message

    async def status(self, leg: int = 0, *, addr: int | None = None) -> SndStatus:
        msg = await self.reply(ReqStatus(leg), addr=addr)
        assert isinstance(msg, SndStatus)
        return msg

    async def transact(
        self, addr: int, message: Message, *, bcast: bool = False, within: float = 0.02
    ) -> list[Frame]:
        """One request; every frame heard within ``within`` (PROTOCOL.md: at most one reply)."""
        frame = Frame(addr=0 if bcast else addr, seq=self.next_seq(), message=message,
                      broadcast=bcast)
        start = len(self.heard)
        await self.stream.write(encode(frame))
        await asyncio.sleep(within)
        return [f for _, f in self.heard[start:]]


# -- one slave on an in-memory pair -------------------------------------------------------------


class SlavePair(RawMaster):
    """A :class:`RawMaster` wired to one real slave (``node``, its ``joints`` by leg, its
    ``serving`` task) over an in-memory stream pair."""

    def __init__(self, node: SlaveNode, joints: list[list[SimJoint]], stream: ByteStream,
                 serving: Serving) -> None:
        super().__init__(stream, node.address)
        self.node = node
        self.joints = joints
        self.supervisor = serving
        self.serving = serving.tasks[node.address]


@asynccontextmanager
async def slave_on_pair(
    address: int = 2,
    legs: int | None = None,
    *,
    wrap: Callable[[MemoryStream], ByteStream] | None = None,
) -> AsyncIterator[tuple[MemoryStream, SlaveNode, list[list[SimJoint]], Serving]]:
    """A slave serving at ``address`` on one end of an in-memory pair (``wrap`` may stand
    between it and its end); yields the master's end, the node, its joints, its supervisor."""
    ours, theirs = stream_pair(("slave", "master"))
    node, joints = simulated_slave(wrap(ours) if wrap else ours, description.load(), address,
                                   legs)
    serving = Serving()
    serving.start(node)
    try:
        yield theirs, node, joints, serving
    finally:
        await serving.close()


def with_slave(
    test: Callable[[SlavePair], Awaitable[None]], legs: int | None = None, address: int = 2
) -> None:
    """Run ``test`` on virtual time against a slave at ``address`` driving ``legs`` legs."""

    async def main() -> None:
        async with slave_on_pair(address, legs) as (end, node, joints, serving):
            pair = SlavePair(node, joints, end, serving)
            reader = asyncio.create_task(pair.reader())
            try:
                await test(pair)
            finally:
                reader.cancel()
                await _settle([reader])

    run_virtual(main())


# -- slaves and a master on one simulated line --------------------------------------------------


class Muted:
    """A slave's drop whose next ``mute`` writes are silenced on the line (its replies lost),
    and whose writes after those wait ``delays[i]`` seconds each first (replies late)."""

    def __init__(self, drop: Drop, bus: SimBus) -> None:
        self.drop = drop
        self.bus = bus
        self.mute = 0
        self.delays: list[float] = []
        #: how many writes it had silenced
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
class BusRig:
    desc: RobotDescription
    bus: SimBus
    master: BusMaster
    drop: Drop
    nodes: dict[int, SlaveNode]
    joints: dict[int, list[list[SimJoint]]]
    links: dict[int, Muted]
    line: Line
    serving: Serving
    helpers: list[asyncio.Task[None]] = field(default_factory=list)

    def silence(self, addr: int, silent: bool = True) -> None:
        self.bus.silence(f"slave{addr}", silent)

    def true_foot(self, addr: int, leg: int) -> Vec3:
        return foot(self.desc, self.joints[addr][leg])

    async def restart(self, addr: int, seed: int = 1) -> SlaveNode:
        """Crash slave ``addr`` and start a fresh one (it has forgotten everything)."""
        await self.serving.end(addr)
        await self.links[addr].close()
        link = Muted(self.bus.attach(f"slave{addr}"), self.bus)
        node, joints = simulated_slave(link, self.desc, addr, seed=seed)
        self.nodes[addr], self.joints[addr], self.links[addr] = node, joints, link
        self.serving.start(node)
        return node

    def raw_master(self, name: str = "raw") -> RawMaster:
        """A frame-level master on a drop of its own (the BusMaster stays idle beside it)."""
        raw = RawMaster(self.bus.attach(name))
        self.helpers.append(asyncio.create_task(raw.reader(), name=name))
        return raw

    async def until(self, cond: Callable[[], bool], within: float, step: float = 0.01) -> bool:
        """Whether ``cond()`` holds within ``within`` virtual seconds."""
        return await until(cond, within, step) < math.inf or cond()


async def _sniff(drop: Drop, line: Line) -> None:
    decoder = Decoder()
    while True:
        data = await drop.read()
        for frame in decoder.feed(data):
            line.heard.append((drop.rx_time, frame))


def on_bus(
    test: Callable[[BusRig], Awaitable[None]],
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
        nodes, joints, links = {}, {}, {}
        for addr in addresses:
            link = Muted(bus.attach(f"slave{addr}"), bus)
            nodes[addr], joints[addr] = simulated_slave(link, desc, addr, seed=addr)
            links[addr] = link
        drop = bus.attach("master")
        master = BusMaster(drop, baud=BAUD, margin=margin, retries=retries, seq_start=0,
                           **master_kw)
        line = Line()
        serving = Serving()
        rig = BusRig(desc, bus, master, drop, nodes, joints, links, line, serving)
        rig.helpers.append(asyncio.create_task(_sniff(bus.attach("sniffer"), line)))
        for node in nodes.values():
            serving.start(node)
        try:
            async with master:
                await test(rig)
        finally:
            for t in rig.helpers:
                t.cancel()
            try:
                await _settle(rig.helpers)
            finally:
                await serving.close()
                bus.close()

    run_virtual(main())
