"""With --physics the recording and the live page carry the physical body: height, roll, pitch,
each stance foot's slip and whether the body touches the floor (issue 18)."""

import asyncio
import math
from pathlib import Path

import pytest

from hexotica.node.simulated import simulated_robot
from hexotica.node.telemetry import BodyTruth, Snapshot
from hexotica.record import Recorder, read_recording
from hexotica.runtime import run_virtual
from hexotica.view.frames import Framer

pytest.importorskip("mujoco", reason="the physics extra (mujoco) is not installed")


def _same(a: BodyTruth, b: BodyTruth) -> bool:
    return (a.height, a.roll, a.pitch, a.contacts, a.body_on_floor) == (
        b.height, b.roll, b.pitch, b.contacts, b.body_on_floor) and repr(a.slip) == repr(b.slip)


def test_a_physical_walk_records_its_body_and_reads_it_back(tmp_path: Path) -> None:
    path = tmp_path / "physics.mcap"

    async def main() -> list[Snapshot]:
        produced: list[Snapshot] = []

        async with simulated_robot(physics="mujoco") as robot:
            async def collect() -> None:
                async for s in robot.telemetry():
                    produced.append(s)

            collector = asyncio.create_task(collect())
            async with Recorder(robot, path):
                await robot.walk()
                await robot.wait(seconds=2.0)
            collector.cancel()
        return produced

    produced = run_virtual(main())
    bodies = {s.t: s.sim.body for s in produced if s.sim is not None and s.sim.body is not None}
    assert len(bodies) > 50
    back = read_recording(path)
    read = [s.sim.body for s in back.snapshots if s.sim is not None and s.sim.body is not None]
    assert len(read) == len(back.snapshots) > 50
    # every snapshot the feed produced reads back the same (the recording's last one, the
    # robot's at the end, came after the feed's)
    same = [_same(b, bodies[s.t]) for s, b in zip(back.snapshots, read, strict=True)
            if s.t in bodies]
    assert len(same) >= len(read) - 1
    assert all(same)
    assert all(0.07 < b.height < 0.1 and abs(b.roll) < 0.1 and abs(b.pitch) < 0.1 for b in read)
    assert any(not math.isnan(v) for b in read for v in b.slip)

    assert back.desc is not None
    frame = Framer(back.desc).frame(back.snapshots[-1])
    body = frame["sim"]["body"]
    assert body["height"] == round(read[-1].height, 5)
    assert set(body) == {"height", "roll", "pitch", "slip", "on_floor"}


def test_a_kinematic_walk_records_no_physical_body(tmp_path: Path) -> None:
    path = tmp_path / "kinematic.mcap"

    async def main() -> None:
        async with simulated_robot() as robot, Recorder(robot, path):
            await robot.walk()
            await robot.wait(seconds=0.5)

    run_virtual(main())
    back = read_recording(path)
    assert back.snapshots
    assert all(s.sim is not None and s.sim.body is None for s in back.snapshots)
    assert back.desc is not None
    assert Framer(back.desc).frame(back.snapshots[-1])["sim"]["body"] is None
