import asyncio
import math

from hexotica.control import description
from hexotica.devices import Drop, SimBus
from hexotica.node.bus_master import BusMaster
from hexotica.node.duplicates import DuplicateWatch
from hexotica.node.slave import simulated_slave
from hexotica.proto import ReqStatus, SndStatus
from hexotica.runtime import run_virtual
from tests.rigs import Muted

BAUD = 115200


class Late:
    """A slave's drop whose every write waits ``delay`` first: a second slave answering later."""

    def __init__(self, drop: Drop, delay: float) -> None:
        self.drop = drop
        self.delay = delay
        self.rx_time = -math.inf

    async def read(self) -> bytes:
        data = await self.drop.read()
        self.rx_time = self.drop.rx_time
        return data

    async def write(self, data: bytes) -> None:
        await asyncio.sleep(self.delay)
        await self.drop.write(data)

    async def close(self) -> None:
        await self.drop.close()


def _run(slaves: list[object], requests: int) -> tuple[DuplicateWatch, list[int], int]:
    """``requests`` status requests to address 1, spaced out, over a watch:
    (watch, alarms, retries)."""

    async def main() -> tuple[DuplicateWatch, list[int], int]:
        desc = description.load()
        bus = SimBus(BAUD)
        nodes = [simulated_slave(make(bus), desc, 1, seed=i)[0]  # type: ignore[operator]
                 for i, make in enumerate(slaves)]
        serving = [asyncio.create_task(n.serve()) for n in nodes]
        alarms: list[int] = []
        watch = DuplicateWatch(bus.attach("master"), on_duplicate=alarms.append)
        master = BusMaster(watch, baud=BAUD, margin=0.002, retries=3, seq_start=0)
        async with master:
            for _ in range(requests):
                assert isinstance(await master.request(1, ReqStatus(0)), SndStatus)
                await asyncio.sleep(0.02)  # a late second answer lands before the next request
        for t in serving:
            t.cancel()
        await asyncio.gather(*serving, return_exceptions=True)
        bus.close()
        return watch, alarms, master.stats.retries

    return run_virtual(main())


def test_two_slaves_answering_one_address_are_counted_and_reported_once() -> None:
    watch, alarms, _ = _run(
        [lambda bus: bus.attach("a"), lambda bus: Late(bus.attach("b"), 0.004)], requests=5
    )
    assert watch.duplicates == {1: 5}
    assert alarms == [1]


def test_one_slave_is_no_duplicate_even_when_a_late_reply_follows_a_retry() -> None:
    def slow_first(bus: SimBus) -> Muted:
        link = Muted(bus.attach("a"), bus)
        link.delays = [0.006]  # the first reply misses its deadline: the master sends a copy
        return link

    watch, alarms, retries = _run([slow_first], requests=5)
    assert retries >= 1  # the copy was sent, and both copies were answered
    assert watch.duplicates == {}
    assert alarms == []


def test_the_window_forgets_old_transactions_across_a_seq_wrap() -> None:
    watch, _, _ = _run([lambda bus: bus.attach("a")], requests=300)
    assert len(watch._seen) <= 64
    assert watch.duplicates == {}
