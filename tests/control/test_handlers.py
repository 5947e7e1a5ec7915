import asyncio
import dataclasses

import pytest

from hexotica.control import description
from hexotica.runtime import TaskState, run_virtual
from tests.rigs import make_legs


@pytest.mark.pure_only
@pytest.mark.parametrize(("traj_hz", "pd_hz"), [(100.0, 1000.0), (50.0, 400.0)])
def test_handlers_run_at_the_configured_rates(traj_hz: float, pd_hz: float) -> None:
    async def main() -> tuple[int, int, int, int]:
        base = description.load()
        desc = dataclasses.replace(
            base,
            control=dataclasses.replace(base.control, trajectory_hz=traj_hz, pd_hz=pd_hz),
        )
        rig = make_legs(2, desc=desc)
        assert rig.handlers.trajectory.rate_hz == traj_hz
        assert rig.handlers.pd.rate_hz == pd_hz
        calls = [0]
        pd_tick = rig.legs[0].pd_tick

        def counting() -> None:
            calls[0] += 1
            pd_tick()

        rig.legs[0].pd_tick = counting  # type: ignore[method-assign]
        rig.handlers.start()
        rig.legs[0].start_stepping(100)
        await asyncio.sleep(2.0)
        await rig.handlers.stop()
        return rig.handlers.trajectory.ticks, rig.handlers.pd.ticks, calls[0], 0

    traj, pd, calls, _ = run_virtual(main())
    # 2 s of virtual time, both ends of the interval possibly counted
    assert traj in (int(2 * traj_hz), int(2 * traj_hz) + 1)
    assert pd in (int(2 * pd_hz), int(2 * pd_hz) + 1)
    assert calls == pd


def test_stopping_the_handlers_brakes_the_legs_and_leaves_no_task() -> None:
    async def main() -> bool:
        rig = make_legs(2)
        task = rig.handlers.start()
        for leg in rig.legs:
            leg.start_stepping(100)
        await asyncio.sleep(0.5)
        await rig.handlers.stop()
        assert task.done()
        assert (rig.handlers.trajectory.state, rig.handlers.pd.state) == (
            TaskState.STOPPED, TaskState.STOPPED)
        return all(j.braked for row in rig.joints for j in row)

    assert run_virtual(main())


def test_a_halt_before_the_ticks_begin_still_ends_them() -> None:
    async def main() -> None:
        rig = make_legs(1)
        task = rig.handlers.start()
        rig.handlers.halt()  # before the task ran at all
        await asyncio.wait_for(task, 1.0)
        assert rig.handlers.trajectory.ticks == 0

    run_virtual(main())


@pytest.mark.pure_only
@pytest.mark.parametrize("tick", ["trajectory_tick", "pd_tick"])
def test_a_raising_step_ends_both_ticks_with_its_error_and_brakes_the_legs(tick: str) -> None:
    async def main() -> None:
        rig = make_legs(2)
        task = rig.handlers.start()
        for leg in rig.legs:
            leg.start_stepping(100)
        await asyncio.sleep(0.3)
        assert not any(j.braked for row in rig.joints for j in row)

        def boom() -> None:
            raise RuntimeError("boom")

        setattr(rig.legs[1], tick, boom)
        with pytest.raises(ExceptionGroup) as info:
            await asyncio.wait_for(task, 1.0)  # it ends: never a loop half alive
        assert info.group_contains(RuntimeError, match="boom")
        assert (rig.handlers.trajectory.state, rig.handlers.pd.state) == (
            TaskState.STOPPED, TaskState.STOPPED)
        assert all(j.braked for row in rig.joints for j in row)
        assert not any(leg.moving for leg in rig.legs)

    run_virtual(main())
