"""Before a retry the master listens: a late reply that begins during the quiet gap is received,
not talked over (SimBus's carrier sense, on virtual time, exact)."""

from __future__ import annotations

import pytest

from hexotica.node.bus_master import BusMaster
from hexotica.proto import ReqStatus, SndStatus
from tests.rigs import MARGIN, BusRig, on_bus


def _normal_reply_start(m: BusMaster, request_bytes: int) -> float:
    """After the request's write: when a prompt slave's reply begins (request, turnaround)."""
    return m.wire_time(request_bytes) + m.turnaround


@pytest.mark.parametrize("into_gap", [0.1, 0.5, 0.9])
def test_a_late_reply_that_begins_in_the_retry_gap_is_received_without_a_collision(
        into_gap: float) -> None:
    async def t(rig: BusRig) -> None:
        m = rig.master
        request = 11  # REQ_STATUS on the wire
        window = m.reply_window(request)
        # slave 1's reply begins this far after the deadline: inside the gap before the retry
        starts_after_deadline = into_gap * m.quiet_gap
        rig.links[1].delays = [window - _normal_reply_start(m, request) + starts_after_deadline]
        reply = await m.request(1, ReqStatus(0))
        assert isinstance(reply, SndStatus)
        assert m.stats.timeouts == 1  # its deadline passed
        assert m.stats.retries == 0  # but the master listened, and heard the reply
        assert rig.bus.stats.collisions == 0
        (sent, _), = rig.line.requests(1)
        (heard, _), = rig.line.replies()
        # the reply began after the deadline, in the gap (it is heard at its last byte)
        began = heard - m.wire_time(19)
        assert began > sent - m.wire_time(request) + window

    on_bus(t, margin=MARGIN)


def test_a_reply_due_as_a_late_loop_wakes_goes_out_before_the_retry() -> None:
    # One loop runs the master and the slave (the simulation). It wakes 30 ms late, after the
    # reply's deadline: the slave's reply and the master's retry are both due in the same turn.
    import asyncio

    from hexotica.control import description
    from hexotica.devices import SimBus
    from hexotica.node.slave import simulated_slave
    from hexotica.runtime import run_virtual
    from tests.rigs import BAUD

    stall = [0.0]

    def wake_latency() -> float:
        late, stall[0] = stall[0], 0.0
        return late

    async def main() -> tuple[object, int, int]:
        bus = SimBus(BAUD)
        node, _ = simulated_slave(bus.attach("slave1"), description.load(), 1, seed=1)
        serving = asyncio.create_task(node.serve())
        master = BusMaster(bus.attach("master"), baud=BAUD, margin=MARGIN, retries=3,
                           seq_start=0)
        try:
            async with master:
                await master.request(1, ReqStatus(0))
                stall[0] = 0.030  # the loop's next wake-up is 30 ms late
                reply = await master.request(1, ReqStatus(0))
        finally:
            serving.cancel()
            await asyncio.gather(serving, return_exceptions=True)
            bus.close()
        return reply, master.stats.retries, bus.stats.collisions

    reply, retries, collisions = run_virtual(main(), wake_latency=wake_latency)
    assert isinstance(reply, SndStatus)
    assert collisions == 0
    assert retries == 0  # the reply, late as the loop, was heard before a retry went out
