"""LoopCore.run_once is asyncio's BaseEventLoop._run_once, step for step: the same events."""

import asyncio
import random
import socket
from collections.abc import Callable
from typing import Any

import pytest

from hexotica.runtime import FixedRateTask, VirtualEventLoop

Trace = list[tuple[str, float]]


async def _scenario(trace: Trace, seed: int) -> int:
    """Timers, cancellations (past asyncio's clean-up threshold), call_soon chains, sleeps,
    timeouts, a fixed-rate tick on the tick heap, and a real socketpair, all logged."""
    loop = asyncio.get_running_loop()
    rng = random.Random(seed)

    def log(what: str) -> Callable[[], None]:
        return lambda: trace.append((what, loop.time()))

    # more than 100 timers, more than half cancelled: asyncio's heap clean-up runs
    handles = [loop.call_at(rng.uniform(0, 0.05), log(f"t{i}")) for i in range(300)]
    for h in rng.sample(handles, 220):
        h.cancel()
    # ties: several timers at one instant, and callbacks queued from callbacks
    for i in range(5):
        loop.call_at(0.02, log(f"tie{i}"))

    def chain(n: int) -> None:
        trace.append((f"chain{n}", loop.time()))
        if n:
            loop.call_soon(chain, n - 1)

    loop.call_at(0.01, chain, 4)
    ticks = FixedRateTask(log("tick"), 1000.0, name="tick")
    ticker = asyncio.create_task(ticks.run())

    async def sleeper(k: int) -> None:
        for j in range(20):
            await asyncio.sleep(rng.choice((0.0, 0.0005, 0.001, 0.0013)))
            trace.append((f"sleeper{k}.{j}", loop.time()))

    async def timed_out() -> None:
        try:
            async with asyncio.timeout(0.0042):
                await asyncio.sleep(1)
        except TimeoutError:
            trace.append(("timeout", loop.time()))

    a, b = socket.socketpair()
    a.setblocking(False)
    got: list[bytes] = []
    loop.add_reader(a.fileno(), lambda: got.append(a.recv(64)))
    try:
        b.send(b"x")
        await asyncio.gather(*(sleeper(k) for k in range(3)), timed_out())
        await asyncio.sleep(0.06)
    finally:
        loop.remove_reader(a.fileno())
        a.close()
        b.close()
    ticks.stop()
    await ticker
    trace.append(("read", float(len(got))))
    return ticks.ticks


def _run(fast: bool, seed: int, monkeypatch: pytest.MonkeyPatch) -> tuple[Trace, int, int]:
    monkeypatch.setattr(VirtualEventLoop, "fast_iterations", fast)
    used: list[int] = []
    original: Any = VirtualEventLoop._run_once

    def counting(self: VirtualEventLoop) -> None:
        used.append(1)
        original(self)

    monkeypatch.setattr(VirtualEventLoop, "_run_once", counting)
    trace: Trace = []
    loop = VirtualEventLoop()
    with asyncio.Runner(loop_factory=lambda: loop) as runner:
        ticks = runner.run(_scenario(trace, seed))
    return trace, ticks, len(used)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_fast_iteration_runs_the_same_events_in_the_same_order(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    fast, fast_ticks, fast_iterations = _run(True, seed, monkeypatch)
    slow, slow_ticks, slow_iterations = _run(False, seed, monkeypatch)
    assert fast == slow
    assert fast_ticks == slow_ticks > 50
    assert fast_iterations == slow_iterations  # not one iteration more or less
    names = {name for name, _ in fast}
    assert {"timeout", "chain0", "tie4", "tick"} <= names
    assert sum(name.startswith("t") and name[1:].isdigit() for name in names) == 80
    assert ("read", 1.0) in fast


def test_debug_mode_uses_asyncio_s_own_iteration(monkeypatch: pytest.MonkeyPatch) -> None:
    class Stub:
        calls = 0

        def run_once(self) -> None:
            Stub.calls += 1

    loop = VirtualEventLoop()
    monkeypatch.setattr(loop, "_core", Stub())
    loop.set_debug(True)

    async def main() -> None:
        await asyncio.sleep(0.1)

    with asyncio.Runner(loop_factory=lambda: loop) as runner:
        runner.run(main())
    assert Stub.calls == 0
    assert loop.time() == pytest.approx(0.1)
