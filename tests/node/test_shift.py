"""The body shift (issue 16 item 3) on virtual time against the simulated ground truth: a lost
leg walks on in the shifting wave, the centre of mass kept inside the support of the legs down
(``robot.sim.observation.margins``), at a share of the healthy tripod's speed."""

from __future__ import annotations

import math
from functools import cache

import pytest

import hexotica
from hexotica.runtime import run_virtual

#: the walk before the leg is lost, the settling after it, the window measured (s)
BEFORE, SETTLE, WINDOW = 3.0, 10.0, 20.0
#: the issue's goals for one lost leg
MARGIN, SHARE = 0.015, 0.30

LEGS = ("FRONT LEFT", "FRONT RIGHT", "MID LEFT", "MID RIGHT", "REAR LEFT", "REAR RIGHT")


def _walk(lost: tuple[str, ...]) -> tuple[float, float, str, float]:
    """The body speed over the window (m/s), the least true margin from the loss on (m), the
    gait walking at the end, and the share of the window's travel that was straight ahead (x,
    the start frame)."""

    async def main() -> tuple[float, float, str, float]:
        async with hexotica.simulated_robot(seed=0) as robot:
            await robot.walk("tripod")
            await robot.wait(seconds=BEFORE)
            for name in lost:
                await robot.disable_leg(name)
            await robot.wait(seconds=SETTLE)
            assert robot.sim is not None
            p0 = robot.sim.pose
            await robot.wait(seconds=WINDOW)
            p1 = robot.sim.pose
            obs = robot.sim.observation
            margins = [m for t, m in zip(obs.t, obs.margins, strict=True)
                       if t >= BEFORE and not math.isnan(m)]
            dist = math.hypot(p1.x - p0.x, p1.y - p0.y)
            return dist / WINDOW, min(margins), robot.driver.gait.name, (p1.x - p0.x) / dist

    return run_virtual(main())


@cache
def _healthy() -> float:
    return _walk(())[0]


@pytest.mark.parametrize("lost", LEGS)
def test_one_lost_leg_walks_on_with_margin_and_speed(lost: str) -> None:
    speed, margin, gait, ahead = _walk((lost,))
    print(f"{lost}: {gait}, {speed * 1000:.1f} mm/s ({speed / _healthy():.0%}), least margin "
          f"{margin * 100:.2f} cm")
    assert margin >= MARGIN, f"{gait}: least margin {margin * 100:.2f} cm"
    assert speed >= SHARE * _healthy(), (
        f"{gait}: {speed * 1000:.1f} mm/s, {speed / _healthy():.0%} of the tripod's")
    assert ahead > 0.99, f"{gait}: {ahead:.3f} of the travel straight ahead"  # no drift


def test_the_shifting_wave_refuses_a_twist_it_would_not_follow() -> None:
    async def main() -> None:
        async with hexotica.simulated_robot(seed=0) as robot:
            await robot.walk("tripod")
            await robot.wait(seconds=BEFORE)
            await robot.disable_leg("FRONT LEFT")
            await robot.wait(seconds=2.0)
            assert robot.gait == "wave (5 legs, shifting)"
            with pytest.raises(ValueError, match="FRONT LEFT out of service the shifting wave"):
                await robot.drive(0.0, 0.0, 0.05)
            with pytest.raises(ValueError, match="forward, backward, left or right only"):
                await robot.drive(0.01, 0.01, 0.0)
            await robot.drive(0.01, 0.0, 0.0)  # forward: walks on
            assert robot.walking

    run_virtual(main())


@pytest.mark.parametrize("lost", ["FRONT RIGHT", "MID LEFT", "REAR LEFT"])
def test_the_shifting_wave_walks_backward_and_forward_again(lost: str) -> None:
    async def main() -> tuple[float, float, float, str]:
        async with hexotica.simulated_robot(seed=0) as robot:
            await robot.walk("tripod")
            await robot.wait(seconds=BEFORE)
            await robot.disable_leg(lost)
            await robot.wait(seconds=6.0)
            await robot.drive(-0.01, 0.0, 0.0)
            await robot.wait(seconds=5.0)  # the phase under way, the start-up at the front
            assert robot.sim is not None
            p0 = robot.sim.pose
            await robot.wait(seconds=10.0)
            p1 = robot.sim.pose
            await robot.drive(0.01, 0.0, 0.0)
            await robot.wait(seconds=5.0)
            p2 = robot.sim.pose
            await robot.wait(seconds=10.0)
            p3 = robot.sim.pose
            obs = robot.sim.observation
            least = min(m for t, m in zip(obs.t, obs.margins, strict=True)
                        if t >= BEFORE and not math.isnan(m))
            return (p1.x - p0.x) / 10.0, (p3.x - p2.x) / 10.0, least, robot.driver.gait.name

    back, ahead, least, gait = run_virtual(main())
    print(f"{lost}: backward {back * 1000:.1f} mm/s, forward again {ahead * 1000:.1f} mm/s, least "
          f"margin {least * 100:.2f} cm ({gait})")
    assert least >= MARGIN
    assert -back >= SHARE * _healthy()
    assert ahead >= SHARE * _healthy()


def test_a_standing_shifting_wave_starts_backward() -> None:
    async def main() -> tuple[float, float]:
        async with hexotica.simulated_robot(seed=0) as robot:
            await robot.walk("tripod")
            await robot.wait(seconds=BEFORE)
            await robot.disable_leg("FRONT LEFT")
            await robot.wait(seconds=4.0)
            await robot.stop()
            await robot.drive(-0.01, 0.0, 0.0)
            await robot.wait(seconds=3.0)
            assert robot.sim is not None
            p0 = robot.sim.pose
            await robot.wait(seconds=10.0)
            obs = robot.sim.observation
            least = min(m for t, m in zip(obs.t, obs.margins, strict=True)
                        if t >= BEFORE and not math.isnan(m))
            return (robot.sim.pose.x - p0.x) / 10.0, least

    back, least = run_virtual(main())
    assert least >= MARGIN
    assert -back >= SHARE * _healthy()


@pytest.mark.parametrize("lost", ["FRONT LEFT", "REAR RIGHT"])
def test_the_shifting_wave_walks_left_and_right(lost: str) -> None:
    async def main() -> tuple[float, float, float, float]:
        async with hexotica.simulated_robot(seed=0) as robot:
            await robot.walk("tripod")
            await robot.wait(seconds=BEFORE)
            await robot.disable_leg(lost)
            await robot.wait(seconds=6.0)
            assert robot.sim is not None
            got = []
            for vy in (0.01, -0.01):
                await robot.drive(0.0, vy, 0.0)
                await robot.wait(seconds=5.0)  # the phase under way, the start-up
                p0 = robot.sim.pose
                await robot.wait(seconds=10.0)
                p1 = robot.sim.pose
                got += [(p1.y - p0.y) / 10.0, abs(p1.x - p0.x) / 10.0]
            obs = robot.sim.observation
            least = min(m for t, m in zip(obs.t, obs.margins, strict=True)
                        if t >= BEFORE and not math.isnan(m))
            left, across_l, right, across_r = got
            print(f"{lost}: left {left * 1000:.1f} mm/s, right {-right * 1000:.1f} mm/s "
                  f"(forward or back {across_l * 1000:.1f}, {across_r * 1000:.1f} mm/s), least "
                  f"margin {least * 100:.2f} cm")
            return left, right, max(across_l, across_r), least

    left, right, across, least = run_virtual(main())
    assert least >= MARGIN
    assert left >= SHARE * _healthy()
    assert -right >= SHARE * _healthy()
    assert across < 0.15 * min(left, -right)


def test_a_leg_lost_walking_backward_walks_on_backward() -> None:
    async def main() -> tuple[float, float, str]:
        async with hexotica.simulated_robot(seed=0) as robot:
            await robot.drive(-0.01, 0.0, 0.0)
            await robot.wait(seconds=BEFORE)
            await robot.disable_leg("MID RIGHT")
            await robot.wait(seconds=6.0)
            assert robot.sim is not None
            p0 = robot.sim.pose
            await robot.wait(seconds=10.0)
            obs = robot.sim.observation
            least = min(m for t, m in zip(obs.t, obs.margins, strict=True)
                        if t >= BEFORE and not math.isnan(m))
            return (robot.sim.pose.x - p0.x) / 10.0, least, robot.gait

    back, least, gait = run_virtual(main())
    assert gait == "wave (5 legs, shifting)"
    assert least >= MARGIN
    assert -back >= SHARE * _healthy()
