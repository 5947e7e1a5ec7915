"""The recording holds the commanded twist (/cmd_vel) and the measured one
(/hexotica/twist/measured from the odometry, /hexotica/twist/truth in a simulation): outside
readers decode them to the bit, our reader gives them back, the replay page shows the same, and a
recording made before these topics still reads (issue 16 item 4)."""

import math
import struct
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory

from hexotica import cli
from hexotica.control.body import Twist
from hexotica.control.odometry import BodyTwists
from hexotica.node.simulated import simulated_robot
from hexotica.node.telemetry import Snapshot
from hexotica.record import Recorder, TwistSample, read_recording
from hexotica.runtime import run_virtual
from hexotica.view.frames import Framer, History
from tests.record.test_recording import record_fake

TWIST_TOPICS = ("/hexotica/twist/measured", "/hexotica/twist/truth")


def _expected(snapshots: list[Snapshot]) -> list[TwistSample]:
    """What BodyTwists measures over ``snapshots``, fed in order (as the recorder does)."""
    twists = BodyTwists()
    out = []
    for s in snapshots:
        twists.feed(s.t, s.pose, None if s.sim is None else s.sim.pose)
        out.append(TwistSample(s.t, twists.measured, twists.truth))
    return out


def _bits(v: float) -> bytes:
    return struct.pack("<d", v)


def _values(t: Twist | None) -> list[bytes]:
    """The recorded vx, vy, wz as bits (NaN while not measured)."""
    vals = (math.nan,) * 3 if t is None else (t.vx, t.vy, t.wz)
    return [_bits(v) for v in vals]


def _decoded(m: object) -> list[bytes]:
    tw = m.twist  # type: ignore[attr-defined]
    assert tw.linear.z == tw.angular.x == tw.angular.y == 0.0
    return [_bits(tw.linear.x), _bits(tw.linear.y), _bits(tw.angular.z)]


def test_the_measured_twist_is_recorded_and_read_to_the_bit(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    robot, _ = record_fake(path, ticks=60, linger=0.01)
    made = [*robot.produced, robot.asked]
    want = _expected(made)
    assert sum(w.measured is None for w in want) == 13  # until poses a quarter second apart
    assert all(w.truth is not None for w in want[13:])
    back = read_recording(path)
    assert back.twists == want
    assert back.messages["/hexotica/twist/measured"] == back.messages["/cmd_vel"] == len(made)
    last = back.summary["twist"]
    assert last["command"] == {"vx": made[-1].command.vx, "vy": made[-1].command.vy,
                               "wz": made[-1].command.wz}
    assert last["measured"] == {"vx": want[-1].measured.vx,  # type: ignore[union-attr]
                                "vy": want[-1].measured.vy,  # type: ignore[union-attr]
                                "wz": want[-1].measured.wz}  # type: ignore[union-attr]
    # any ROS 2 reader (mcap-ros2-support), bit for bit, NaN included
    seen: dict[str, list[list[bytes]]] = {t: [] for t in TWIST_TOPICS}
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _s, channel, message, decoded in reader.iter_decoded_messages(topics=TWIST_TOPICS):
            assert decoded.header.frame_id == "base_link"
            assert message.sequence == len(seen[channel.topic]) + 1  # the snapshot's number
            seen[channel.topic].append(_decoded(decoded))
    assert seen["/hexotica/twist/measured"] == [_values(w.measured) for w in want]
    assert seen["/hexotica/twist/truth"] == [_values(w.truth) for w in want]
    # the replay page measures the same from the snapshots read back (to a few ulps: the
    # headings travel as quaternions)
    history = History()
    assert back.desc is not None
    framer = Framer(back.desc)
    for s, w in zip(back.snapshots, want, strict=True):
        history.add(s)
        frame = framer.frame(s, history.twists)["twist"]
        for got, recorded in ((history.twists.measured, w.measured),
                              (history.twists.truth, w.truth)):
            assert (got is None) == (recorded is None)
            if got is not None and recorded is not None:
                assert [got.vx, got.vy, got.wz] == pytest.approx(
                    [recorded.vx, recorded.vy, recorded.wz], rel=1e-12, abs=1e-12)
    assert frame["measured"] == {"vx": round(w.measured.vx, 5),  # type: ignore[union-attr]
                                 "vy": round(w.measured.vy, 5),  # type: ignore[union-attr]
                                 "wz": round(w.measured.wz, 5)}  # type: ignore[union-attr]


def test_rosbags_decodes_the_twists_to_the_bit(tmp_path: Path) -> None:
    rosbag2 = pytest.importorskip("rosbags.rosbag2")
    typesys = pytest.importorskip("rosbags.typesys")
    path = tmp_path / "run.mcap"
    robot, _ = record_fake(path, ticks=30, linger=0.01)
    want = _expected([*robot.produced, robot.asked])
    store = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
    seen: dict[str, list[list[bytes]]] = {t: [] for t in (*TWIST_TOPICS, "/cmd_vel")}
    with rosbag2.Reader(path) as reader:
        connections = [c for c in reader.connections if c.topic in seen]
        assert {c.msgtype for c in connections} == {"geometry_msgs/msg/TwistStamped"}
        for connection, _t, raw in reader.messages(connections=connections):
            seen[connection.topic].append(_decoded(store.deserialize_cdr(raw, connection.msgtype)))
    assert seen["/hexotica/twist/measured"] == [_values(w.measured) for w in want]
    assert seen["/hexotica/twist/truth"] == [_values(w.truth) for w in want]
    made = [*robot.produced, robot.asked]
    assert seen["/cmd_vel"] == [_values(s.command) for s in made]


def test_without_a_simulation_only_the_measured_twist_is_recorded(tmp_path: Path) -> None:
    path = tmp_path / "hw.mcap"
    robot, _ = record_fake(path, sim=False, ticks=30, linger=0.01)
    back = read_recording(path)
    assert "/hexotica/twist/truth" not in back.messages
    assert back.twists == _expected([*robot.produced, robot.asked])
    assert all(w.truth is None for w in back.twists)
    assert back.twists[-1].measured is not None


def _drop(src: Path, dst: Path, topics: tuple[str, ...]) -> None:
    """Copy a recording without ``topics``: as the recorder wrote it before they were."""
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    with src.open("rb") as f, dst.open("wb") as out:
        w = Writer(out)
        w.start(profile="ros2", library="test")
        for r in StreamReader(f).records:
            if isinstance(r, Schema):
                schemas[r.id] = w.register_schema(r.name, r.encoding, r.data)
            elif isinstance(r, Channel) and r.topic not in topics:
                channels[r.id] = w.register_channel(r.topic, r.message_encoding,
                                                    schemas[r.schema_id], r.metadata)
            elif isinstance(r, Message) and r.channel_id in channels:
                w.add_message(channels[r.channel_id], r.log_time, r.data, r.publish_time,
                              r.sequence)
            elif isinstance(r, Metadata):
                w.add_metadata(r.name, r.metadata)
        w.finish()  # type: ignore[no-untyped-call]


def test_a_recording_made_before_the_twist_topics_reads_and_replays(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    new, old = tmp_path / "new.mcap", tmp_path / "old.mcap"
    robot, _ = record_fake(new, ticks=30)
    _drop(new, old, TWIST_TOPICS)
    back, again = read_recording(new), read_recording(old)
    assert not set(TWIST_TOPICS) & set(again.messages)
    assert again.damage == ""
    assert again.snapshots == back.snapshots
    assert len(again.snapshots) == len(robot.produced)
    assert again.twists == []
    assert len(back.twists) == len(back.snapshots)
    for path, said in ((old, "no measured twist recorded"), (new, "the measured twist recorded")):
        assert cli.main(["replay", str(path), "--view", "127.0.0.1:0", "--seconds", "0.01"]) == 0
        err = capsys.readouterr().err
        assert "30 snapshots" in err
        assert said in err


def test_a_simulated_walk_records_a_measured_twist_that_follows_the_command(
    tmp_path: Path,
) -> None:
    path = tmp_path / "walk.mcap"

    async def main() -> None:
        async with simulated_robot() as robot, Recorder(robot, path):
            await robot.drive(0.04, 0.0, 0.0)
            await robot.wait(seconds=4.0)

    run_virtual(main())
    back = read_recording(path)
    assert len(back.twists) == len(back.snapshots) > 150
    assert back.twists == _expected(back.snapshots)
    steady = [w for w in back.twists if w.t > back.twists[0].t + 2.0]
    assert steady
    for w in steady:
        assert w.measured is not None
        assert w.truth is not None
    # forward at the commanded speed, give or take, and hardly sideways or turning
    mean = [sum(getattr(w.measured, k) for w in steady) / len(steady) for k in ("vx", "vy", "wz")]
    true = [sum(getattr(w.truth, k) for w in steady) / len(steady) for k in ("vx", "vy", "wz")]
    for got in (mean, true):
        assert got[0] == pytest.approx(0.04, rel=0.25)
        assert abs(got[1]) < 0.005
        assert abs(got[2]) < 0.02
