"""A short simulated walk of the real Robot, recorded and read back."""

import asyncio
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

import hexotica
from hexotica.node.telemetry import Snapshot, as_dict
from hexotica.record import Recorder, read_recording
from hexotica.record.schemas import TOPICS
from hexotica.runtime import run_virtual
from tests.record.test_recording import same

SECONDS = 1.0


def _walk(path: Path) -> dict[str, Any]:
    async def main() -> dict[str, Any]:
        produced: list[Snapshot] = []

        async def collect(robot: hexotica.Robot) -> None:
            async for s in robot.telemetry():
                produced.append(s)

        async with hexotica.simulated_robot(seed=1) as robot:
            collector = asyncio.create_task(collect(robot))
            async with Recorder(robot, path) as rec:
                await robot.walk()
                await robot.wait(seconds=SECONDS)
                await robot.drive(0.02, 0.01, 0.2)
                await robot.wait(seconds=SECONDS)
                await robot.stop()  # standing: no transaction in flight as the recording ends
            collector.cancel()
            return {"odometry": robot.odometry, "requests": robot.master_stats.requests,
                    "broadcasts": robot.master_stats.broadcasts,
                    "produced": produced, "rec": rec}

    return run_virtual(main())


@pytest.fixture(scope="module")
def walked(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    path = tmp_path_factory.mktemp("rec") / "walk.mcap"
    return path, _walk(path)


def test_a_recorded_walk_matches_the_robots_own_figures(
    walked: tuple[Path, dict[str, Any]],
) -> None:
    path, run = walked
    counts: dict[str, int] = {}
    last_odometry = None
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _s, channel, _m, decoded in reader.iter_decoded_messages(log_time_order=True):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/hexotica/pose/odometry":
                last_odometry = decoded.pose.position
    # no error latched, no pose_body in this walk
    assert set(counts) >= {t.name for t in TOPICS} - {"/hexotica/errors", "/hexotica/pose/body"}
    rec = run["rec"]
    assert counts == dict(rec.counts)
    # one snapshot per gait tick (50 Hz), every per-snapshot topic once per snapshot
    snapshots = counts["/hexotica/state"]
    assert snapshots == rec.snapshots
    back = read_recording(path)
    span = back.snapshots[-1].t - back.snapshots[0].t
    assert abs(snapshots - span * 50) <= 2
    assert span > 2 * SECONDS
    for topic in ("/tf", "/joint_states", "/joint_commands", "/hexotica/legs", "/hexotica/bus",
                  "/hexotica/sim", "/hexotica/feet/true", "/cmd_vel"):
        assert counts[topic] == snapshots, topic
    # every transaction the master made (the stop's STOP_LEG broadcast among them), and the last
    # pose is the robot's odometry
    start = back.run["bus_at_start"]
    made = (run["requests"] - start["requests"]) + (run["broadcasts"] - start["broadcasts"])
    assert run["broadcasts"] > start["broadcasts"]
    assert counts["/hexotica/transactions"] == made > 100
    assert last_odometry is not None
    assert last_odometry.x == pytest.approx(run["odometry"].x, abs=1e-12)
    assert last_odometry.y == pytest.approx(run["odometry"].y, abs=1e-12)
    assert run["odometry"].x > 0.02


def test_a_recorded_walk_reads_back_into_the_robots_snapshots(
    walked: tuple[Path, dict[str, Any]],
) -> None:
    path, run = walked
    back = read_recording(path)
    assert len(back.snapshots) == run["rec"].snapshots
    times = [s.t for s in back.snapshots]
    assert times == sorted(times)
    last = back.snapshots[-1]
    same(as_dict(last.pose), as_dict(run["odometry"]))
    # every snapshot recorded is, to float precision, the one the robot produced at that time
    produced = {s.t: s for s in run["produced"]}
    matched = [s for s in back.snapshots if s.t in produced]
    assert len(matched) >= len(back.snapshots) - 1
    for s in matched:
        same(as_dict(s), as_dict(produced[s.t]), f"t={s.t}")
    assert last.sim is not None
    assert len(last.sim.joints) == 18
    bus, start = back.summary["bus"], back.run["bus_at_start"]
    made = (bus["requests"] - start["requests"]) + (bus["broadcasts"] - start["broadcasts"])
    assert back.summary["transactions"] == len(back.transactions) == made
    same(back.summary["odometry"], as_dict(run["odometry"]))
    assert back.desc is not None
    # the command changed half-way: the recording shows it
    assert {s.command.wz for s in back.snapshots} >= {0.0, 0.2}


def test_hexotica_walk_record_writes_the_walk(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    from hexotica.cli import main

    path = tmp_path / "walk.mcap"
    argv = ["walk", "--seconds", "2", "--plot", str(tmp_path / "w.png"), "--record", str(path)]
    assert main(argv) == 0
    back = read_recording(path)
    assert back.summary["snapshots"] == len(back.snapshots) >= 95
    assert back.summary["transactions"] == len(back.transactions) > 50
    assert back.snapshots[-1].sim is not None
    assert back.snapshots[-1].pose.x > 0.0
    with pytest.raises(SystemExit) as exc:
        main(["walk", "--seconds", "1", "--record", str(tmp_path)])
    assert exc.value.code == 2
    assert "--record" in capsys.readouterr().err


def test_stacked_enters_in_order_and_leaves_in_reverse() -> None:
    import contextlib
    from collections.abc import AsyncIterator

    from hexotica.cli.recording import stacked

    seen: list[str] = []

    @contextlib.asynccontextmanager
    async def one(name: str) -> AsyncIterator[None]:
        seen.append(f"in {name}")
        yield
        seen.append(f"out {name}")

    async def main() -> None:
        async with stacked(one("record"), contextlib.nullcontext(), one("view")):
            seen.append("run")

    run_virtual(main())
    assert seen == ["in record", "in view", "run", "out view", "out record"]
