"""The rigs supervise the slaves they start: a slave's failure never passes silently."""

import asyncio

import pytest

from hexotica.node.slave import SlaveFailed
from hexotica.proto import Ack, Instruction, Quit
from tests.rigs import BusRig, SlavePair, on_bus, with_slave


def boom() -> None:
    raise RuntimeError("boom")


@pytest.mark.pure_only
def test_a_slave_that_failed_on_its_own_fails_the_test() -> None:
    async def t(m: SlavePair) -> None:
        m.node.legs[0].trajectory_tick = boom  # type: ignore[method-assign]
        await asyncio.sleep(0.05)
        assert await m.reply(Quit()) == Ack(Instruction.QUIT)
        await asyncio.sleep(0.01)

    with pytest.raises(ExceptionGroup) as info:
        with_slave(t)
    assert info.group_contains(SlaveFailed)


@pytest.mark.pure_only
def test_unless_the_test_expected_it() -> None:
    async def t(rig: BusRig) -> None:
        rig.serving.allow_failure = True
        rig.nodes[1].legs[0].trajectory_tick = boom  # type: ignore[method-assign]
        await asyncio.sleep(0.05)
        await rig.master.request(1, Quit())
        await asyncio.sleep(0.01)
        assert rig.serving.tasks[1].done()

    on_bus(t)
