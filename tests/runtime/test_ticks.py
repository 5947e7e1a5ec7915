"""The virtual loop's periodic-tick fast path: the tie order, hand-over to the loop, errors."""

import asyncio
import functools
from typing import Any

import pytest

from hexotica.runtime import FixedRateTask, VirtualEventLoop, run_virtual, virtual_clock_of


def record_ticks(rates: list[tuple[str, float]], seconds: float,
                 extra: object = None) -> list[tuple[float, str]]:
    """Run a FixedRateTask per (name, rate) for ``seconds``; every (time, name) in order."""
    log: list[tuple[float, str]] = []

    async def main() -> None:
        loop = asyncio.get_running_loop()

        def step(name: str) -> None:
            log.append((loop.time(), name))

        tasks = [FixedRateTask(functools.partial(step, name), hz, name=name)
                 for name, hz in rates]
        running = [t.start() for t in tasks]
        if callable(extra):
            extra(loop, log)
        await asyncio.sleep(seconds)
        for t in tasks:
            t.stop()
        await asyncio.gather(*running)

    run_virtual(main())
    return log


def test_at_one_instant_faster_rates_tick_first_whatever_the_start_order() -> None:
    log = record_ticks([("gait", 50.0), ("traj", 100.0), ("pd", 1000.0)], 0.0405)
    at_zero = [name for t, name in log if t == 0.0]
    assert at_zero == ["pd", "traj", "gait"]
    at_20ms = [name for t, name in log if t == pytest.approx(0.02, abs=1e-12)]
    assert at_20ms == ["pd", "traj", "gait"]
    assert [name for _, name in log].count("pd") == 41


def test_equal_rates_tick_in_the_order_their_tasks_started() -> None:
    log = record_ticks([("b", 100.0), ("a", 100.0), ("c", 100.0)], 0.035)
    assert [name for _, name in log] == ["b", "a", "c"] * 4


def test_a_tick_runs_before_an_asyncio_timer_due_at_the_same_instant() -> None:
    def timer(loop: asyncio.AbstractEventLoop, log: list[tuple[float, str]]) -> None:
        loop.call_at(0.01, lambda: log.append((loop.time(), "call_at")))

    log = record_ticks([("pd", 1000.0)], 0.0115, timer)
    i = log.index((0.01, "call_at"))
    assert log[i - 1][1] == "pd"
    assert log[i - 1][0] == pytest.approx(0.01, abs=1e-12)
    assert log[i + 1][0] > 0.01


def test_a_callback_a_tick_queues_runs_before_the_next_tick_at_the_same_instant() -> None:
    log: list[str] = []

    async def main() -> None:
        loop = asyncio.get_running_loop()
        def pd() -> None:
            log.append("pd")
            loop.call_soon(log.append, "soon")

        fast = FixedRateTask(pd, 1000.0)
        slow = FixedRateTask(lambda: log.append("traj"), 100.0)
        tasks = [slow.start(), fast.start()]
        await asyncio.sleep(0.0005)
        fast.stop()
        slow.stop()
        await asyncio.gather(*tasks)

    run_virtual(main())
    assert log == ["pd", "soon", "traj"]


def test_ticks_come_from_the_tick_heap_and_not_from_asyncio_timers() -> None:
    async def main() -> tuple[int, int]:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualEventLoop)
        timers = 0
        call_at = loop.call_at

        def counting(*args: Any, **kwargs: Any) -> asyncio.TimerHandle:
            nonlocal timers
            timers += 1
            return call_at(*args, **kwargs)

        loop.call_at = counting  # type: ignore[method-assign, assignment]
        task = FixedRateTask(lambda: None, 1000.0)
        running = task.start()
        await asyncio.sleep(0.0995)  # one timer of our own
        task.stop()
        await running
        return loop.ticks_run, timers

    ticks, timers = run_virtual(main())
    assert ticks == 100
    assert timers == 1


def test_with_wake_latency_the_fast_path_is_off_and_tasks_use_timers() -> None:
    async def main() -> tuple[object, int]:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualEventLoop)
        task = FixedRateTask(lambda: None, 1000.0)
        running = task.start()
        await asyncio.sleep(0.01)
        task.stop()
        await running
        return loop.tick_timer(lambda: None, 1.0), loop.ticks_run

    timer, ticks = run_virtual(main(), wake_latency=lambda: 0.0)
    assert timer is None
    assert ticks == 0


def test_an_error_from_a_tick_callback_goes_to_the_loop_exception_handler() -> None:
    seen: list[BaseException] = []

    async def main() -> None:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualEventLoop)
        loop.set_exception_handler(lambda _loop, ctx: seen.append(ctx["exception"]))
        timer = loop.tick_timer(lambda: 1 / 0, 10.0)
        assert timer is not None
        timer.arm(0.5)
        armed_twice = loop.tick_timer(lambda: seen.append(KeyError("cancelled ran")), 10.0)
        assert armed_twice is not None
        armed_twice.arm(0.2)
        armed_twice.cancel()
        await asyncio.sleep(1.0)

    run_virtual(main())
    assert len(seen) == 1
    assert isinstance(seen[0], ZeroDivisionError)


def test_the_virtual_clock_is_the_loop_time_reader() -> None:
    async def main() -> bool:
        loop = asyncio.get_running_loop()
        clock = virtual_clock_of(loop.time)
        await asyncio.sleep(0.25)
        return clock is not None and clock.now == loop.time() == 0.25

    assert run_virtual(main())
    plain = asyncio.new_event_loop()
    try:
        assert virtual_clock_of(plain.time) is None
    finally:
        plain.close()
