import asyncio
import random
import selectors

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hexotica.runtime import (
    FixedRateTask,
    HybridWait,
    PreciseEventLoop,
    VirtualEventLoop,
    precise_loop_factory,
    run_precise,
    run_virtual,
)
from hexotica.runtime.precise import _margin_for_spin

POLL_COST = 5e-6  # each loop iteration that does not wait costs 5 us of (virtual) time


class _BusyClockLoop(VirtualEventLoop):
    """Virtual time that also moves while the loop spins: a deterministic stand-in for a real
    loop, on which a hybrid wait must (and can) spin."""

    is_virtual = False


def _run_busy(main_factory, seed: int = 1, mean_latency: float = 80e-6):  # type: ignore[no-untyped-def]
    rng = random.Random(seed)
    with asyncio.Runner(
        loop_factory=lambda: _BusyClockLoop(
            wake_latency=lambda: rng.expovariate(1 / mean_latency), poll_cost=POLL_COST
        )
    ) as runner:
        return runner.run(main_factory())


def _hybrid_task(wait: HybridWait, seconds: float) -> FixedRateTask:
    task = FixedRateTask(lambda: None, 1000.0, wait=wait)

    async def main() -> None:
        running = task.start()
        await asyncio.sleep(seconds)
        task.stop()
        await running

    _run_busy(main)
    return task


def test_fixed_margin_wakes_on_time_unless_the_os_oversleeps_it() -> None:
    wait = HybridWait(margin=400e-6)
    task = _hybrid_task(wait, 2.0)
    late = task.stats.lateness_samples()
    on_time = late <= POLL_COST + 1e-12
    # Exponential(80 us) oversleeps 400 us in e^-5 = 0.7% of the wakes: only those are late.
    assert wait.late_wakes / wait.waits == pytest.approx(np.exp(-5), abs=0.004)
    assert np.count_nonzero(~on_time) <= wait.late_wakes
    assert late.min() >= 0.0
    assert np.percentile(late, 50) <= POLL_COST


def test_plain_timer_on_the_same_clock_is_late_by_the_oversleep() -> None:
    task = FixedRateTask(lambda: None, 1000.0, wait=None)

    async def main() -> None:
        running = task.start()
        await asyncio.sleep(2.0)
        task.stop()
        await running

    _run_busy(main)
    assert task.stats.lateness_p50 == pytest.approx(80e-6 * np.log(2), rel=0.15)


def test_adaptive_margin_covers_the_quantile_when_the_budget_allows() -> None:
    wait = HybridWait(spin_budget=1.0, quantile=0.99, guard=0.0)
    task = _hybrid_task(wait, 4.0)
    p99_oversleep = 80e-6 * np.log(100)
    assert wait.margin == pytest.approx(p99_oversleep, rel=0.25)
    assert task.stats.lateness_p50 <= POLL_COST
    assert wait.late_wakes / wait.waits < 0.03  # warm-up (initial margin) included


def test_adaptive_margin_keeps_spinning_within_the_budget() -> None:
    wait = HybridWait(spin_budget=0.05, quantile=0.999)
    _hybrid_task(wait, 4.0)
    # mean(max(0, M - X)) = 50 us for X ~ Exp(80 us) gives M ~ 93 us, well under p99.9 (553 us).
    assert wait.margin < 150e-6
    assert wait.spin_fraction == pytest.approx(0.05, abs=0.02)


def test_sleep_until_coroutine_reaches_the_deadline_exactly_or_just_after() -> None:
    wait = HybridWait(margin=300e-6)

    async def main() -> list[float]:
        loop = asyncio.get_running_loop()
        late = []
        for k in range(1, 200):
            deadline = k * 0.002
            await wait.sleep_until(deadline)
            late.append(loop.time() - deadline)
        return late

    late = np.array(_run_busy(main))
    assert late.min() >= 0
    assert np.percentile(late, 50) <= POLL_COST
    assert wait.spin_time > 0


def test_hybrid_wait_never_spins_on_a_virtual_loop() -> None:
    wait = HybridWait(margin=300e-6)
    task = FixedRateTask(lambda: None, 1000.0, wait=wait)

    async def main() -> float:
        await wait.sleep_until(0.5)
        running = task.start()
        await asyncio.sleep(1.0)
        task.stop()
        await running
        return asyncio.get_running_loop().time()

    assert run_virtual(main()) == 1.5
    assert task.wait is None
    assert wait.spin_time == 0
    assert task.ticks == 1001


@given(
    st.lists(st.floats(0, 1e-3), min_size=1, max_size=50),
    st.floats(0, 5e-4),
)
def test_margin_for_spin_solves_the_mean_spin_equation(samples: list[float], spin: float) -> None:
    s = sorted(samples)
    m = _margin_for_spin(s, spin)
    mean_spin = np.mean(np.maximum(0.0, m - np.array(s)))
    assert m >= s[0]
    assert mean_spin == pytest.approx(spin, abs=1e-12)


@pytest.mark.parametrize("kwargs", [{"margin": -1e-6}, {"spin_budget": 0}, {"quantile": 1.5}])
def test_bad_hybrid_parameters_are_refused(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):  # noqa: PT011 - the message names the parameter
        HybridWait(**kwargs)  # type: ignore[arg-type]


def test_precise_loop_uses_select_and_auto_picks_a_hybrid_wait() -> None:
    async def main() -> tuple[bool, bool]:
        loop = asyncio.get_running_loop()
        task = FixedRateTask(lambda: task.stop(), 1000.0)  # one tick, due at once: no sleeping
        await task.run()
        selector = loop._selector  # type: ignore[attr-defined]
        return isinstance(selector, selectors.SelectSelector), isinstance(task.wait, HybridWait)

    assert run_precise(main()) == (True, True)
    with asyncio.Runner(loop_factory=precise_loop_factory) as runner:
        assert isinstance(runner.get_loop(), PreciseEventLoop)


def test_auto_uses_plain_timers_on_an_ordinary_loop() -> None:
    async def main() -> HybridWait | None:
        task = FixedRateTask(lambda: task.stop(), 1000.0)
        await task.run()
        return task.wait

    assert asyncio.run(main()) is None


def test_coroutine_step_with_a_hybrid_wait_runs_on_time() -> None:
    wait = HybridWait(margin=400e-6)

    async def step() -> None:
        await asyncio.sleep(0)

    task = FixedRateTask(step, 1000.0, wait=wait)

    async def main() -> None:
        running = task.start()
        await asyncio.sleep(0.5)
        task.stop()
        await running

    _run_busy(main)
    assert task.ticks >= 495
    assert np.percentile(task.stats.lateness_samples(), 50) <= POLL_COST
    assert wait.waits == task.ticks - 1  # tick 0 is due at once
    assert wait.spin_time > 0


@pytest.mark.parametrize("coroutine", [False, True])
def test_stop_while_spinning_cancels_the_spin(coroutine: bool) -> None:
    calls = 0

    def sync_step() -> None:
        nonlocal calls
        calls += 1

    async def async_step() -> None:
        sync_step()

    task = FixedRateTask(
        async_step if coroutine else sync_step, 1000.0, wait=HybridWait(margin=400e-6)
    )

    async def main() -> None:
        running = task.start()
        await asyncio.sleep(0.0107)  # inside tick 11's spin window (10.6 .. 11.0 ms)
        task.stop()
        await running
        assert task.wait is not None
        spun = task.wait.spin_time
        await asyncio.sleep(0.01)
        assert task.wait.spin_time == spun
        loop = asyncio.get_running_loop()
        assert not [h for h in loop._scheduled if not h.cancelled()]  # type: ignore[attr-defined]

    with asyncio.Runner(loop_factory=lambda: _BusyClockLoop(poll_cost=POLL_COST)) as runner:
        runner.run(main())
    assert calls == 11  # ticks 0..10; tick 11 never ran


def test_precise_loop_lowers_the_timer_slack_while_open_and_restores_it() -> None:
    from hexotica.runtime.precise import _get_timer_slack

    before = _get_timer_slack()
    if before is None:
        pytest.skip("timer slack is a Linux prctl")
    loop = PreciseEventLoop()
    try:
        assert loop.timer_slack_ns == 1
    finally:
        loop.close()
    assert _get_timer_slack() == before
    untouched = PreciseEventLoop(timer_slack_ns=None)
    try:
        assert untouched.timer_slack_ns == before
    finally:
        untouched.close()


def test_adaptive_margin_stays_within_budget_when_wakes_are_late_by_up_to_a_period() -> None:
    """Like epoll's whole-millisecond rounding: the margin must not grow past the period."""
    rng = random.Random(5)
    wait = HybridWait()
    task = FixedRateTask(lambda: None, 1000.0, wait=wait)

    async def main() -> None:
        running = task.start()
        await asyncio.sleep(3.0)
        task.stop()
        await running

    with asyncio.Runner(
        loop_factory=lambda: _BusyClockLoop(
            wake_latency=lambda: rng.uniform(0, 1e-3), poll_cost=POLL_COST
        )
    ) as runner:
        runner.run(main())
    assert wait.margin < 0.9e-3
    assert wait.spin_fraction < 0.12 * 1.5
    assert wait.waits > task.ticks / 3  # it still sleeps, so it keeps learning
