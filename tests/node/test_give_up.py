import asyncio

import pytest

from hexotica.devices import stream_pair
from hexotica.node.bus_master import (
    EMERGENCY_COPIES,
    BusMaster,
    EmergencyStopped,
    SlaveUnreachable,
)
from hexotica.proto import (
    ALL_LEGS,
    Ack,
    Frame,
    Instruction,
    MoveLeg,
    ReqStatus,
    StopLeg,
    encode,
)
from hexotica.runtime import run_virtual
from tests.rigs import BusRig as Rig
from tests.rigs import on_bus

EPS = 1e-9
WINDOW = 0.5


def _attempt(m: BusMaster, message: MoveLeg | ReqStatus) -> float:
    """The line time one missed copy costs: its reply window and the quiet gap after it."""
    wire = len(encode(Frame(addr=2, seq=0, message=message)))
    return m.reply_window(wire) + m.quiet_gap


def test_a_slave_silent_for_less_than_the_window_is_kept_and_the_request_succeeds() -> None:
    async def t(rig: Rig) -> None:
        loop = asyncio.get_running_loop()
        m = rig.master
        rig.silence(2)
        t0 = loop.time()
        loop.call_later(0.3, rig.silence, 2, False)
        reply = await m.request(2, MoveLeg(0, 1, 100))
        assert reply == Ack(Instruction.MOVE_LEG)
        took = loop.time() - t0
        # answered by the first copy sent after it came back
        assert 0.3 < took < 0.3 + 2 * _attempt(m, MoveLeg(0, 1, 100))
        copies = rig.line.requests(2)
        assert len(copies) > 4  # far more than the old policy's four attempts
        assert {f.seq for _, f in copies} == {0}
        assert {f.message for _, f in copies} == {MoveLeg(0, 1, 100)}
        assert rig.nodes[2].stats.executed == 1
        assert m.reachable(2)
        assert m.stats.unreachable == 0
        assert m.stats.slave(2).longest_silence == pytest.approx(took, abs=1e-6)
        assert m.silence(2) == 0.0

    on_bus(t, give_up=WINDOW)


def test_a_slave_silent_for_longer_is_given_up_within_the_window_plus_one_transaction() -> None:
    async def t(rig: Rig) -> None:
        loop = asyncio.get_running_loop()
        m = rig.master
        rig.silence(2)
        t0 = loop.time()
        with pytest.raises(SlaveUnreachable) as exc:
            await m.request(2, MoveLeg(0, 1, 100))
        took = loop.time() - t0
        old_transaction = 4 * _attempt(m, MoveLeg(0, 1, 100))
        assert WINDOW <= took <= WINDOW + old_transaction
        # at the first deadline after the window: less than one attempt later
        assert took < WINDOW + _attempt(m, MoveLeg(0, 1, 100))
        assert exc.value.silent == pytest.approx(took, abs=EPS)
        assert exc.value.attempts == len(rig.line.requests(2))
        assert "s of silence; marked unreachable" in str(exc.value)
        assert not m.reachable(2)
        # its silence goes on: the next request to it makes one attempt only
        before = len(rig.line.requests(2))
        with pytest.raises(SlaveUnreachable) as again:
            await m.request(2, ReqStatus(0))
        assert again.value.attempts == 1
        assert len(rig.line.requests(2)) == before + 1
        # and the others were never affected
        assert await m.request(1, ReqStatus(0))

    on_bus(t, give_up=WINDOW)


def test_the_window_does_not_give_up_before_the_retries_are_spent() -> None:
    async def t(rig: Rig) -> None:
        rig.silence(2)
        with pytest.raises(SlaveUnreachable) as exc:
            await rig.master.request(2, ReqStatus(0))
        assert exc.value.attempts == 4  # a window shorter than one attempt: the retries rule

    on_bus(t, give_up=0.001)


def test_other_slaves_requests_go_on_between_the_copies_to_a_silent_one() -> None:
    async def t(rig: Rig) -> None:
        loop = asyncio.get_running_loop()
        m = rig.master
        rig.silence(2)
        loop.call_later(0.2, rig.silence, 2, False)
        waiting = asyncio.create_task(m.request(2, MoveLeg(0, 1, 100)))
        answered = 0
        while not waiting.done():
            await m.request(1, ReqStatus(0))
            answered += 1
        assert waiting.result() == Ack(Instruction.MOVE_LEG)
        assert answered > 10  # one slave-1 transaction between each two copies to slave 2
        assert rig.nodes[2].stats.executed == 1

    on_bus(t, give_up=WINDOW)


def test_two_tasks_requesting_one_slave_keep_exactly_once() -> None:
    async def t(rig: Rig) -> None:
        m = rig.master
        rig.links[1].mute = 1  # the first reply is lost: the first request is retried
        first, second = MoveLeg(0, 1, 100), MoveLeg(1, 2, 90)
        replies = await asyncio.gather(m.request(1, first), m.request(1, second))
        assert list(replies) == [Ack(Instruction.MOVE_LEG)] * 2
        node = rig.nodes[1]
        assert node.stats.executed == 2
        assert dict(node.stats.executions) == {(0, first): 1, (1, second): 1}
        assert dict(m.stats.sent) == {(1, 0, first): 1, (1, 1, second): 1}
        assert m.stats.acknowledged == m.stats.sent

    on_bus(t, give_up=WINDOW)


def test_emergency_stop_sends_its_copies_and_returns_within_its_bound_whatever_the_margin() -> None:
    async def t(rig: Rig) -> None:
        loop = asyncio.get_running_loop()
        m = rig.master
        assert m.margin == 10.0
        await m.request(1, MoveLeg(0, 2, 50))
        assert rig.nodes[1].legs[0].moving
        rig.silence(2)
        walking = asyncio.create_task(m.request(2, MoveLeg(0, 1, 100)))
        await asyncio.sleep(0.05)  # its first copy is on the line, its deadline 10 s away
        t0 = loop.time()
        written = await m.emergency_stop()
        took = loop.time() - t0
        assert written == EMERGENCY_COPIES
        assert took <= m.emergency_stop_bound()
        assert took == pytest.approx(EMERGENCY_COPIES * m.emergency_period, abs=EPS)
        # the request in flight ended at once, and sent no copy after the stop
        with pytest.raises(EmergencyStopped):
            await walking
        stops = [(at, f) for at, f in rig.line.heard
                 if f.broadcast and f.message == StopLeg(ALL_LEGS)]
        assert len(stops) == EMERGENCY_COPIES
        assert len(rig.line.requests(2)) == 1
        assert m.stats.emergency_copies == EMERGENCY_COPIES
        # every leg of every slave stopped
        assert all(not leg.moving for node in rig.nodes.values() for leg in node.legs)
        # and the bus goes on afterwards
        assert await m.request(1, ReqStatus(0))

    on_bus(t, margin=10.0, give_up=WINDOW)


class _Stuck:
    """A stream whose writes never complete (a serial port that stopped draining)."""

    async def read(self) -> bytes:
        await asyncio.Event().wait()
        return b""

    async def write(self, data: bytes) -> None:
        await asyncio.Event().wait()

    async def close(self) -> None:
        pass


def test_emergency_stop_returns_within_its_bound_on_a_stream_that_never_drains() -> None:
    async def main() -> None:
        loop = asyncio.get_running_loop()
        m = BusMaster(_Stuck(), baud=115200, margin=10.0)
        t0 = loop.time()
        assert await m.emergency_stop(copies=3) == 0
        assert loop.time() - t0 == pytest.approx(m.emergency_stop_bound(3), abs=EPS)
        await m.close()

    run_virtual(main())


def test_give_up_must_be_finite_and_not_negative() -> None:
    a, _ = stream_pair()
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="give_up"):
            BusMaster(a, baud=115200, give_up=bad)


def test_emergency_stop_after_a_cancelled_request_leaves_the_next_one_working() -> None:
    async def t(rig: Rig) -> None:
        m = rig.master
        rig.silence(2)
        walking = asyncio.create_task(m.request(2, MoveLeg(0, 1, 100)))
        await asyncio.sleep(0.001)  # its first copy is on the line
        walking.cancel()
        await asyncio.gather(walking, return_exceptions=True)
        assert await m.emergency_stop(copies=2) == 2
        rig.silence(2, False)
        assert await m.request(2, ReqStatus(0))  # waits out the abandoned one, then answers

    on_bus(t, give_up=WINDOW)
