"""Two legs lost (issue 16 item 3), on virtual time against the simulated ground truth: a pair
that leaves a walkable set walks on at 15% of the healthy tripod's speed with a 1 cm margin;
every other pair fails with one line that names both legs and the best margin found."""

from __future__ import annotations

import itertools
import math

import pytest

import hexotica
from hexotica.node.modes import RobotFailed
from hexotica.runtime import run_virtual

NAMES = ("FRONT RIGHT", "FRONT LEFT", "MID RIGHT", "MID LEFT", "REAR RIGHT", "REAR LEFT")
#: the healthy tripod's speed on this seed (m/s; tests/node/test_shift.py measures it)
TRIPOD = 0.0461
BEFORE, SETTLE, WINDOW = 3.0, 10.0, 20.0

#: the pairs that leave a walkable set (the shifting wave's plan: docs/faults.md): the
#: diagonals and the two mid legs; every other pair stops
WALKS = {("FRONT RIGHT", "REAR LEFT"), ("FRONT LEFT", "REAR RIGHT"), ("MID RIGHT", "MID LEFT")}
PAIRS = list(itertools.combinations(NAMES, 2))


@pytest.mark.parametrize(("a", "b"), PAIRS)
def test_two_lost_legs_walk_on_or_stop_naming_both_and_the_best_margin(a: str, b: str) -> None:
    async def main() -> tuple[float, float] | str:
        async with hexotica.simulated_robot(seed=0) as robot:
            await robot.walk("tripod")
            await robot.wait(seconds=BEFORE)
            try:
                await robot.disable_leg(a)
                await robot.disable_leg(b)
                await robot.wait(seconds=SETTLE)
                assert robot.sim is not None
                p0 = robot.sim.pose
                await robot.wait(seconds=WINDOW)
            except RobotFailed as exc:
                return str(exc)
            p1 = robot.sim.pose
            obs = robot.sim.observation
            least = min(m for t, m in zip(obs.t, obs.margins, strict=True)
                        if t >= BEFORE and not math.isnan(m))
            return math.hypot(p1.x - p0.x, p1.y - p0.y) / WINDOW, least

    got = run_virtual(main())
    print(f"{a} + {b}:", got if isinstance(got, str) else
          f"{got[0] * 1000:.1f} mm/s ({got[0] / TRIPOD:.0%}), least margin {got[1] * 100:.2f} cm")
    assert isinstance(got, str) != ((a, b) in WALKS), got
    if isinstance(got, str):
        assert "\n" not in got
        assert "no statically stable gait is left without" in got
        assert a in got, got
        assert b in got, got
        assert "best margin" in got
    else:
        speed, least = got
        assert least >= 0.01, f"least margin {least * 100:.2f} cm"
        assert speed >= 0.15 * TRIPOD, f"{speed * 1000:.1f} mm/s"
