import asyncio
import math
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from hexotica.node.telemetry import as_dict
from hexotica.record import Recorder, RecordingError, RecordingReadError, read_recording
from hexotica.record.schemas import TOPICS
from hexotica.runtime import run_virtual
from tests.record.fakes import FakeRobot

SIM_TOPICS = {t.name for t in TOPICS if t.sim_only}


def same(a: Any, b: Any, where: str = "") -> None:
    """Equal as plain data, floats to a few ulps (headings travel as quaternions)."""
    if isinstance(a, float) or isinstance(b, float):
        assert a is not None, where
        assert b is not None, where
        assert math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12) or (
            math.isnan(a) and math.isnan(b)), f"{where}: {a} != {b}"
    elif isinstance(a, dict):
        assert isinstance(b, dict), where
        assert a.keys() == b.keys(), where
        for k in a:
            same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list), where
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            same(x, y, f"{where}[{i}]")
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def record_fake(path: Path, *, sim: bool = True, ticks: int = 30,
                linger: float = 0.0) -> tuple[FakeRobot, Recorder]:
    async def main() -> tuple[FakeRobot, Recorder]:
        robot = FakeRobot(3, sim=sim)
        async with Recorder(robot, path) as rec:
            await robot.run(ticks)
            await asyncio.sleep(linger)
        robot.close()
        return robot, rec

    return run_virtual(main())


def test_snapshots_and_transactions_read_back_as_the_robot_made_them(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    robot, rec = record_fake(path, linger=0.01)
    back = read_recording(path)
    # every snapshot of the feed, then the robot's own of the moment the recording ended
    made = [*robot.produced, robot.asked]
    assert len(back.snapshots) == len(made) == rec.snapshots
    for i, (got, want) in enumerate(zip(back.snapshots, made, strict=True)):
        same(as_dict(got), as_dict(want), f"snapshot {i}")
    assert back.snapshots[-1].t == pytest.approx(robot.produced[-1].t + 0.01)
    assert len(back.transactions) == len(robot.transactions_made) == rec.transactions
    for i, (tx, tx_made) in enumerate(zip(back.transactions, robot.transactions_made,
                                          strict=True)):
        assert type(tx.request) is type(tx_made.request)
        assert type(tx.reply) is type(tx_made.reply)
        same(as_dict(tx), as_dict(tx_made), f"transaction {i}")
    assert back.at(back.snapshots[5].t + 0.001) == back.snapshots[5]
    assert back.at(-1.0) == back.snapshots[0]


def test_any_ros2_reader_decodes_every_topic_and_counts_match_the_summary(
    tmp_path: Path,
) -> None:
    path = tmp_path / "run.mcap"
    robot, rec = record_fake(path, ticks=25)
    counts: dict[str, int] = {}
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema is not None
            assert schema.encoding == "ros2msg"
            assert channel.message_encoding == "cdr"
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/joint_states":
                assert len(decoded.name) == len(decoded.position) == 18
                assert decoded.name[0] == "front_right_coxa"
            assert message.log_time == message.publish_time
        stats = summary.statistics
        assert stats is not None
        by_id = {c.id: c.topic for c in summary.channels.values()}
        assert {by_id[i]: n for i, n in stats.channel_message_counts.items()} == counts
    back = read_recording(path)
    assert back.summary["messages"] == counts == dict(rec.counts) == back.messages
    assert set(counts) == {t.name for t in TOPICS}
    snapshots = len(robot.produced)  # the robot's snapshot at the end is of the same instant
    assert back.summary["snapshots"] == snapshots == counts["/joint_states"] == counts["/tf"]
    assert back.summary["transactions"] == counts["/hexotica/transactions"] == 4 * 25
    assert counts["/robot_description"] == 1
    assert counts["/hexotica/errors"] == 2  # leg 2's error appeared, then cleared
    same(back.summary["odometry"], as_dict(back.snapshots[-1].pose))
    assert back.desc == robot.desc
    assert "<robot" in back.urdf
    assert back.run["hips"][0] == [0.15, -0.06, 0.0]


def test_without_a_simulation_the_sim_topics_are_absent(tmp_path: Path) -> None:
    path = tmp_path / "hw.mcap"
    record_fake(path, sim=False, ticks=5)
    back = read_recording(path)
    assert not SIM_TOPICS & set(back.messages)
    assert all(s.sim is None for s in back.snapshots)
    assert back.summary["simulated"] is False


def test_an_unwritable_path_fails_on_entry(tmp_path: Path) -> None:
    async def main() -> None:
        robot = FakeRobot()
        async with Recorder(robot, tmp_path / "missing" / "run.mcap"):
            pass

    with pytest.raises(RecordingError, match="cannot write"):
        run_virtual(main())


def test_a_file_that_is_not_a_recording_is_refused_in_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(RecordingReadError, match="not a hexotica recording"):
        read_recording(bad)
    with pytest.raises(RecordingReadError, match="cannot read"):
        read_recording(tmp_path / "none.mcap")


def test_a_recording_cut_short_reads_up_to_the_damage(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    record_fake(path, ticks=200)
    whole = read_recording(path)
    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    back = read_recording(cut)
    assert back.summary == {}
    assert back.run == whole.run
    assert 0 < len(back.snapshots) < len(whole.snapshots)
    assert back.snapshots == whole.snapshots[: len(back.snapshots)]
