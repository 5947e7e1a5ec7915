import asyncio
import math
from dataclasses import replace

import pytest

from hexotica.control.body import Pose
from hexotica.node.telemetry import Snapshot
from hexotica.runtime import run_virtual
from hexotica.view import Replay, Rewind
from tests.view.fake_robot import FakeRobot


def _snapshots(n: int, dt: float = 0.02, t0: float = 1.0) -> list[Snapshot]:
    robot = FakeRobot()
    robot.walking = True
    out = []
    for k in range(n):
        robot.t = t0 + k * dt
        out.append(replace(robot.snapshot(), pose=Pose(x=0.01 * k)))
    return out


def test_snapshots_come_at_the_pace_they_were_recorded_scaled_by_speed() -> None:
    snaps = _snapshots(50)

    async def main() -> list[tuple[float, object]]:
        loop = asyncio.get_running_loop()
        replay = Replay(snaps, speed=2.0)
        seen: list[tuple[float, object]] = []
        start = loop.time()
        async for item in replay.items():
            seen.append((loop.time() - start, item))
            if not replay.playing:
                break
            if len(seen) > 200:
                break
        return seen

    seen = run_virtual(main(), start=1000.0)  # the loop's clock does not start at 0
    _, first = seen[0]
    assert isinstance(first, Rewind)
    assert list(first.snapshots) == snaps[:1]
    shown = [(w, s) for w, s in seen[1:] if isinstance(s, Snapshot)]
    assert [s for _, s in shown] == snaps[1:]
    for wall, snap in shown:
        assert wall == pytest.approx((snap.t - snaps[0].t) / 2.0, abs=1e-9)


def test_seek_rewinds_with_the_window_before_the_new_position() -> None:
    snaps = _snapshots(1000)  # 20 s

    async def main() -> Rewind:
        replay = Replay(snaps, playing=False, window=5.0)
        items = replay.items()
        assert isinstance(await anext(items), Rewind)
        replay.seek(15.5)
        rewind = await anext(items)
        assert isinstance(rewind, Rewind)
        assert replay.status()["t"] == pytest.approx(15.5)
        replay.play()
        nxt = await anext(items)
        assert isinstance(nxt, Snapshot)
        assert nxt.t == pytest.approx(15.52)
        return rewind

    rewind = run_virtual(main())
    times = [s.t for s in rewind.snapshots]
    assert times[-1] == pytest.approx(15.5)
    assert times[0] == pytest.approx(10.5)


def test_play_at_the_end_starts_again_and_seek_clamps() -> None:
    snaps = _snapshots(10)

    async def main() -> None:
        replay = Replay(snaps, playing=False)
        replay.seek(1e9)
        assert replay.index == len(snaps) - 1
        replay.play()
        assert replay.index == 0
        replay.seek(-5.0)
        assert replay.index == 0
        with pytest.raises(ValueError, match="finite"):
            replay.seek(math.nan)
        reply = await replay.command({"type": "toggle"})
        assert reply["type"] == "status"
        assert reply["playing"] is False
        with pytest.raises(ValueError, match="replay takes"):
            await replay.command({"type": "key", "key": "a"})
        with pytest.raises(ValueError, match="speed"):
            await replay.command({"type": "speed", "value": 0})

    run_virtual(main())


def test_an_empty_or_unordered_recording_is_refused() -> None:
    with pytest.raises(ValueError, match="no snapshots"):
        Replay([])
    snaps = _snapshots(3)
    with pytest.raises(ValueError, match="time order"):
        Replay([snaps[1], snaps[0]])
