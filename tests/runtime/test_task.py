import asyncio
import contextlib
import random
import signal
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from hexotica.runtime import (
    FixedRateTask,
    Overrun,
    TaskState,
    run_virtual,
)


def _run_for(task: FixedRateTask, seconds: float) -> None:
    async def main() -> None:
        running = task.start()
        await asyncio.sleep(seconds)
        task.stop()
        await running

    run_virtual(main())


@pytest.mark.parametrize("rate_hz", [1000.0, 333.0, 50.0])
def test_rate_is_exact_over_a_long_run(rate_hz: float) -> None:
    times: list[float] = []
    task = FixedRateTask(lambda: times.append(asyncio.get_running_loop().time()), rate_hz)
    seconds = 60.0
    _run_for(task, seconds - 0.5 / rate_hz)  # stop half a period before the last tick
    expected = round(seconds * rate_hz)
    assert task.ticks == len(times) == expected
    assert times == [k / rate_hz for k in range(expected)]  # absolute deadlines, to the bit
    assert task.stats.missed == task.stats.overruns == 0


def test_coroutine_step_runs_on_the_same_absolute_schedule() -> None:
    times: list[float] = []

    async def step() -> None:
        loop = asyncio.get_running_loop()
        times.append(loop.time())
        await asyncio.sleep(0.0004)  # shorter than a period: no overrun

    task = FixedRateTask(step, 1000.0)
    _run_for(task, 9.9995)
    assert times == [k / 1000.0 for k in range(10_000)]
    assert task.stats.overruns == 0


def test_start_at_sets_tick_zero_deadline() -> None:
    times: list[float] = []

    async def main() -> None:
        task = FixedRateTask(
            lambda: times.append(asyncio.get_running_loop().time()), 10.0, start_at=5.0
        )
        running = task.start()
        await asyncio.sleep(5.25)
        task.stop()
        await running

    run_virtual(main())
    assert times == [5.0, 5.1, 5.2]


def test_overrun_skips_missed_ticks_and_counts_them() -> None:
    times: list[float] = []

    async def step() -> None:
        loop = asyncio.get_running_loop()
        times.append(loop.time())
        if len(times) == 3:  # tick 2 runs for 3.5 periods: ticks 3, 4, 5 are due meanwhile
            await asyncio.sleep(0.0035)

    task = FixedRateTask(step, 1000.0)
    _run_for(task, 0.0095)
    # tick 2 ends at 5.5 ms: the latest due tick (5) runs at once, 3 and 4 are skipped; no burst.
    assert times == pytest.approx([0.0, 0.001, 0.002, 0.0055, 0.006, 0.007, 0.008, 0.009])
    assert task.stats.missed == 2
    assert task.stats.overruns == 1
    assert task.ticks == 8


def test_late_wake_skips_to_the_latest_due_tick() -> None:
    late = iter([0.0, 0.0, 0.0042])  # tick 0 needs no wake; the wake for tick 3 is 4.2 ms late

    times: list[float] = []
    task = FixedRateTask(lambda: times.append(asyncio.get_running_loop().time()), 1000.0)

    async def main() -> None:
        running = task.start()
        await asyncio.sleep(0.0085)
        task.stop()
        await running

    run_virtual(main(), wake_latency=lambda: next(late, 0.0))
    assert times == pytest.approx([0.0, 0.001, 0.002, 0.0072, 0.008])
    assert task.stats.missed == 4  # ticks 3..6 superseded by tick 7
    assert task.stats.overruns == 0


def test_catch_up_runs_every_missed_tick_back_to_back() -> None:
    times: list[float] = []

    async def step() -> None:
        times.append(asyncio.get_running_loop().time())
        if len(times) == 3:
            await asyncio.sleep(0.0035)

    task = FixedRateTask(step, 1000.0, overrun=Overrun.CATCH_UP)
    _run_for(task, 0.0095)
    assert times == pytest.approx(
        [0.0, 0.001, 0.002, 0.0055, 0.0055, 0.0055, 0.006, 0.007, 0.008, 0.009]
    )
    assert task.stats.missed == 0
    assert task.ticks == 10


@pytest.mark.parametrize("coroutine", [False, True])
def test_cancellation_leaves_nothing_running(coroutine: bool) -> None:
    calls = 0

    def sync_step() -> None:
        nonlocal calls
        calls += 1

    async def async_step() -> None:
        sync_step()
        await asyncio.sleep(0.0002)

    async def main() -> None:
        task = FixedRateTask(async_step if coroutine else sync_step, 1000.0)
        running = task.start()
        await asyncio.sleep(0.0101)
        running.cancel()
        with pytest.raises(asyncio.CancelledError):
            await running
        assert task.state is TaskState.STOPPED
        before = calls
        await asyncio.sleep(1.0)
        assert calls == before == 11
        assert asyncio.all_tasks() == {asyncio.current_task()}
        loop = asyncio.get_running_loop()
        assert not [h for h in loop._scheduled if not h.cancelled()]  # type: ignore[attr-defined]

    run_virtual(main())


@pytest.mark.parametrize(("coroutine", "ends_at"), [(False, 0.04), (True, 0.042)])
def test_stop_from_inside_the_step_finishes_run_at_once(coroutine: bool, ends_at: float) -> None:
    # at once, not at the next deadline: a coroutine step's stop is seen right after the step
    # (a check mypy, keeping the flag's narrowing from the check before the step, took for
    # unreachable)
    task: FixedRateTask

    def stop_at_four() -> None:
        if task.ticks == 4:
            task.stop()

    async def slow_step() -> None:
        await asyncio.sleep(0.002)
        stop_at_four()

    task = FixedRateTask(slow_step if coroutine else stop_at_four, 100.0)

    async def main() -> float:
        await task.run()
        return asyncio.get_running_loop().time()

    assert run_virtual(main()) == pytest.approx(ends_at)
    assert task.ticks == 5


def test_stop_before_the_task_started_runs_nothing() -> None:
    calls: list[None] = []
    task = FixedRateTask(lambda: calls.append(None), 100.0)

    async def main() -> None:
        running = task.start()
        task.stop()
        await running

    run_virtual(main())
    assert calls == []
    assert task.state is TaskState.STOPPED


def test_cancelled_before_it_began_the_task_is_stopped_and_can_run_later() -> None:
    task = FixedRateTask(lambda: None, 100.0)

    async def main() -> None:
        running = task.start()
        running.cancel()
        with pytest.raises(asyncio.CancelledError):
            await running
        assert task.state is TaskState.STOPPED
        again = task.start()
        await asyncio.sleep(0.095)
        task.stop()
        await again

    run_virtual(main())
    assert task.ticks == 10


def test_a_stopped_task_can_run_again_and_keeps_its_statistics() -> None:
    task = FixedRateTask(lambda: None, 1000.0)
    _run_for(task, 0.0095)
    _run_for(task, 0.0095)
    assert task.ticks == 20


def test_step_error_propagates_out_of_run_and_taskgroup() -> None:
    def step() -> None:
        if task.ticks == 2:
            raise ValueError("joint 2 pot disconnected")

    task = FixedRateTask(step, 1000.0)

    async def main() -> None:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(task.run())

    with pytest.raises(ExceptionGroup) as info:
        run_virtual(main())
    assert info.group_contains(ValueError, match="pot disconnected")
    assert task.state is TaskState.STOPPED


def test_plain_callable_returning_a_coroutine_is_refused() -> None:
    async def work() -> None:
        pass

    task = FixedRateTask(lambda: work(), 10.0)
    with pytest.raises(TypeError, match="coroutine function"):
        run_virtual(task.run())


def test_running_twice_at_once_is_refused() -> None:
    task = FixedRateTask(lambda: None, 10.0)

    async def main() -> None:
        running = task.start()
        await asyncio.sleep(0.05)
        with pytest.raises(RuntimeError, match="already running"):
            await task.run()
        task.stop()
        await running

    run_virtual(main())


@pytest.mark.parametrize("rate", [0.0, -5.0, float("inf"), float("nan")])
def test_bad_rate_is_refused(rate: float) -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        FixedRateTask(lambda: None, rate)


def test_runs_inside_an_already_running_loop_beside_other_tasks() -> None:
    """A host application's loop: its own tasks, a queue, and our 1 kHz task among them."""

    async def host() -> tuple[int, list[int], list[float]]:
        loop = asyncio.get_running_loop()
        queue: asyncio.Queue[int] = asyncio.Queue()
        handled: list[int] = []
        joint_angle = [0.0]
        angles: list[float] = []

        def control_step() -> None:  # reads what the host's tasks produced
            joint_angle[0] += 0.001
            if loop.time() >= 0.1 * (len(angles) + 1) - 1e-9:
                angles.append(round(joint_angle[0], 6))

        async def host_producer() -> None:
            for i in range(20):
                await asyncio.sleep(0.0137)
                await queue.put(i)

        async def host_consumer() -> None:
            while len(handled) < 20:
                handled.append(await queue.get())

        task = FixedRateTask(control_step, 1000.0, name="leg handler")
        async with asyncio.TaskGroup() as tg:
            tg.create_task(host_producer())
            tg.create_task(host_consumer())
            tg.create_task(task.run())
            await asyncio.sleep(0.3)  # the host decides when to stop its components
            task.stop()
        return task.ticks, handled, angles

    ticks, handled, angles = run_virtual(host())
    assert ticks == 301
    assert handled == list(range(20))
    assert angles == [0.101, 0.201, 0.301]


def test_statistics_agree_with_numpy_on_the_same_samples() -> None:
    rng = random.Random(3)
    times: list[float] = []
    task = FixedRateTask(
        lambda: times.append(asyncio.get_running_loop().time()), 1000.0, window=1000
    )

    async def main() -> None:
        running = task.start()
        await asyncio.sleep(2.4995)
        task.stop()
        await running

    # Wakes come late by up to 0.9 periods: every tick runs, in its own period.
    run_virtual(main(), wake_latency=lambda: min(rng.expovariate(1 / 50e-6), 900e-6))
    lateness = np.array(times) - np.arange(len(times)) / 1000.0
    assert task.ticks == len(times) == 2500
    window = lateness[-1000:]
    np.testing.assert_allclose(task.stats.lateness_samples(), window, atol=1e-12)
    for q in (50, 99, 99.9):
        assert task.stats.lateness(q) == pytest.approx(np.percentile(window, q), abs=1e-12)
    summary = task.stats.summary()
    assert summary.lateness_p99 == pytest.approx(np.percentile(window, 99), abs=1e-12)
    assert summary.lateness_max == pytest.approx(lateness.max(), abs=1e-12)  # over every tick
    assert summary.ticks == 2500
    assert summary.exec_mean > 0


def test_same_seed_same_lateness_samples() -> None:
    def once(seed: int) -> list[float]:
        rng = random.Random(seed)
        task = FixedRateTask(lambda: None, 1000.0)

        async def main() -> None:
            running = task.start()
            await asyncio.sleep(0.5)
            task.stop()
            await running

        run_virtual(main(), wake_latency=lambda: rng.uniform(0, 2.5e-3))
        assert task.stats.missed > 0  # latencies beyond a period: skipping is part of the replay
        return [*task.stats.lateness_samples(), task.stats.missed, task.stats.overruns]

    assert once(11) == once(11)
    assert once(11) != once(12)


def test_step_error_after_stop_in_the_same_step_still_propagates() -> None:
    task: FixedRateTask

    def step() -> None:
        if task.ticks == 2:
            task.stop()
            raise ValueError("leg 4 lost its pot after stop")

    task = FixedRateTask(step, 1000.0)

    with pytest.raises(ValueError, match="after stop"):
        run_virtual(task.run())
    assert task.state is TaskState.STOPPED


def _clock_advancing_step(times: list[float], at_tick: int, seconds: float) -> object:
    def step() -> None:
        loop = asyncio.get_running_loop()
        times.append(loop.time())
        if len(times) == at_tick + 1:  # the step "runs" for `seconds` of virtual time
            loop._clock.now += seconds  # type: ignore[attr-defined]

    return step


def test_callable_step_overrun_skips_missed_ticks_on_virtual_time() -> None:
    times: list[float] = []
    task = FixedRateTask(_clock_advancing_step(times, 2, 0.0035), 1000.0)  # type: ignore[arg-type]
    _run_for(task, 0.0095)
    # tick 2 ends at 5.5 ms: tick 5 runs at once, 3 and 4 are skipped and counted
    assert times == pytest.approx([0.0, 0.001, 0.002, 0.0055, 0.006, 0.007, 0.008, 0.009])
    assert task.stats.missed == 2
    assert task.stats.overruns == 1
    assert task.ticks == 8


def test_callable_step_overrun_catch_up_runs_every_tick_on_virtual_time() -> None:
    times: list[float] = []
    step = _clock_advancing_step(times, 2, 0.0035)
    task = FixedRateTask(step, 1000.0, overrun=Overrun.CATCH_UP)  # type: ignore[arg-type]
    _run_for(task, 0.0095)
    assert times == pytest.approx(
        [0.0, 0.001, 0.002, 0.0055, 0.0055, 0.0055, 0.006, 0.007, 0.008, 0.009]
    )
    assert task.stats.missed == 0
    assert task.stats.overruns == 3  # ticks 2, 3 and 4 each end after the next deadline
    assert task.ticks == 10


@contextlib.contextmanager
def alarm(seconds: float) -> Iterator[None]:
    """Turn a spin that never yields (the bug under test) into a failure, not a hung suite."""

    def ring(*_: object) -> None:
        # SystemExit: asyncio hands any other exception of a callback to its exception handler
        raise SystemExit(f"still running after {seconds} s of wall time")

    old = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


async def _async_nothing() -> None:
    pass


@pytest.mark.parametrize("step", [lambda: None, _async_nothing], ids=["callable", "coroutine"])
def test_a_rate_whose_period_does_not_move_the_deadline_is_refused_by_run(
    step: Callable[[], object],
) -> None:
    task = FixedRateTask(step, 1e300)

    async def main() -> None:
        await task.run()

    with alarm(20.0), pytest.raises(ValueError, match="does not advance a deadline"):
        run_virtual(main(), start=1e5)
    assert task.state is TaskState.IDLE
    assert task.ticks == 0
