"""Recordings at their edges: wall-clock stamps, rosbag2's QoS metadata, files the reader
must refuse in one line or read up to their damage, and a disk that is full."""

import errno
import io
import json
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer

from hexotica import cli
from hexotica.record import Recorder, RecordingError, RecordingReadError, read_recording
from hexotica.record.schemas import TOPIC, TOPICS
from hexotica.runtime import run_virtual
from tests.record.fakes import FakeRobot
from tests.record.test_recording import record_fake

#: 2026-12-18 12:00:00 UTC, the wall clock the recorder is given
WALL = 1_797_595_200_000_000_000


def _record(path: Path, ticks: int = 10) -> FakeRobot:
    async def main() -> FakeRobot:
        robot = FakeRobot(3)
        async with Recorder(robot, path, wall_clock=lambda: WALL):
            await robot.run(ticks)
        robot.close()
        return robot

    return run_virtual(main())


# -- item 7: stamps are wall-clock time ----------------------------------------------------


def test_stamps_are_wall_clock_ns_and_the_run_time_stays_in_the_messages(
    tmp_path: Path,
) -> None:
    path = tmp_path / "run.mcap"
    robot = _record(path)
    seen = 0
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        run = reader.get_summary()
        assert run is not None
        metadata = {m.name: m for m in reader.iter_metadata()}
        origin = json.loads(metadata["hexotica.run"].metadata["origin_ns"])
        t_start = json.loads(metadata["hexotica.run"].metadata["t_start"])
        assert origin == WALL - round(t_start * 1e9)  # the wall clock at run time 0
        for _s, channel, message, decoded in reader.iter_decoded_messages():
            assert message.log_time == message.publish_time
            assert message.log_time > 1_700_000_000 * 10**9  # not 1970
            if hasattr(decoded, "header"):
                stamp = decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec
                assert stamp == message.log_time, channel.topic
            if channel.topic in ("/hexotica/state", "/hexotica/transactions"):
                assert message.log_time == origin + round(decoded.t * 1e9)
                seen += 1
    assert seen > 10
    # the reader goes by the run time: the snapshots are the robot's, times and all
    back = read_recording(path)
    assert [s.t for s in back.snapshots] == [s.t for s in robot.produced]
    assert back.damage == ""


def test_a_recording_stamped_from_zero_as_before_reads_the_same(tmp_path: Path) -> None:
    new, old = tmp_path / "new.mcap", tmp_path / "old.mcap"
    _record(new)
    back = read_recording(new)
    _copy(new, old, shift=back.run["origin_ns"])  # log times from the run's start, as before
    with old.open("rb") as f:
        assert min(m.log_time for _s, _c, m in make_reader(f).iter_messages()) < 10**9
    again = read_recording(old)
    assert again.snapshots == back.snapshots
    assert repr(again.transactions) == repr(back.transactions)  # equal, NaN round trips too


# -- item 8: rosbag2's QoS metadata ----------------------------------------------------------


def test_every_channel_carries_rosbag2_qos_latched_for_the_static_topics(
    tmp_path: Path,
) -> None:
    # rosbag2's YAML, up to its metadata version 8 (what Humble writes): rmw's enum values
    YAML = pytest.importorskip("ruamel.yaml").YAML
    path = tmp_path / "run.mcap"
    _record(path)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    channels = {c.topic: c for c in summary.channels.values()}
    assert len(channels) > 10
    for topic, channel in channels.items():
        (profile,) = YAML(typ="safe").load(channel.metadata["offered_qos_profiles"])
        latched = topic in ("/tf_static", "/robot_description")
        assert profile["reliability"] == 1, topic  # RMW_QOS_POLICY_RELIABILITY_RELIABLE
        assert profile["durability"] == (1 if latched else 2), topic  # TRANSIENT_LOCAL, VOLATILE
        assert TOPIC[topic].latched is latched


def test_rosbags_reads_the_qos_and_every_message(tmp_path: Path) -> None:
    rosbags = pytest.importorskip("rosbags.rosbag2")
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability

    path = tmp_path / "run.mcap"
    _record(path)
    with rosbags.Reader(path) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        assert set(by_topic) <= {t.name for t in TOPICS}
        for topic, connection in by_topic.items():
            (qos,) = connection.ext.offered_qos_profiles
            assert qos.reliability is QosReliability.RELIABLE, topic
            assert qos.history is QosHistory.KEEP_LAST, topic
            want = (QosDurability.TRANSIENT_LOCAL if topic in ("/tf_static", "/robot_description")
                    else QosDurability.VOLATILE)
            assert qos.durability is want, topic
        times = [t for _c, t, _raw in reader.messages()]
        assert reader.duration < 10**9  # ten ticks at 50 Hz, and the start
    assert min(times) >= WALL - 10**9


# -- item 9: files the reader refuses in one line, or reads up to the damage ----------------


def _copy(src: Path, dst: Path, *, metadata: Callable[[Metadata], dict[str, str]] | None = None,
          message: Callable[[Channel, Message, int], bytes] | None = None,
          shift: int = 0) -> None:
    """Copy a recording record by record, through a fresh writer (uncompressed chunks),
    changing the metadata or messages on the way (``shift``: ns taken off every log time)."""
    channels: dict[int, Channel] = {}
    numbers: dict[str, int] = {}
    with src.open("rb") as f, dst.open("wb") as out:
        w = Writer(out)
        w.start(profile="ros2", library="test")
        for r in StreamReader(f).records:
            if isinstance(r, Schema):
                w.register_schema(r.name, r.encoding, r.data)
            elif isinstance(r, Channel):
                channels[r.id] = r
                w.register_channel(r.topic, r.message_encoding, r.schema_id, r.metadata)
            elif isinstance(r, Message):
                topic = channels[r.channel_id].topic
                n = numbers[topic] = numbers.get(topic, 0) + 1
                data = r.data if message is None else message(channels[r.channel_id], r, n)
                w.add_message(r.channel_id, r.log_time - shift, data, r.publish_time - shift,
                              r.sequence)
            elif isinstance(r, Metadata):
                w.add_metadata(r.name, r.metadata if metadata is None else metadata(r))
        w.finish()  # type: ignore[no-untyped-call]


def _replay(path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int | None, str]:
    """``hexotica replay PATH`` for a moment: its exit status and standard error."""
    try:
        status: int | None = cli.main(["replay", str(path), "--view", "127.0.0.1:0",
                                       "--seconds", "0.01"])
    except SystemExit as exc:
        status = exc.code if isinstance(exc.code, int) else None
    return status, capsys.readouterr().err


def test_our_topic_names_with_other_types_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    path = tmp_path / "other.mcap"
    with path.open("wb") as f:
        w = Ros2Writer(f)
        schema = w.register_msgdef("std_msgs/msg/String", "string data")
        for i in range(3):
            for topic in ("/hexotica/state", "/tf", "/hexotica/legs"):
                w.write_message(topic, schema, {"data": f"not ours {i}"}, log_time=i,
                                publish_time=i, sequence=i)
        w.finish()  # type: ignore[no-untyped-call]
    with pytest.raises(RecordingReadError,
                       match="is std_msgs/msg/String, expected hexotica_msgs/msg/GaitState"):
        read_recording(path)
    status, err = _replay(path, capsys)
    assert status == 1
    assert "not a hexotica recording" in err
    assert err.count("\n") == 1


@pytest.mark.parametrize("hips", ['"5"', "[1, 2]", '[["a", 0, 0]]', "{"])
def test_run_metadata_of_a_wrong_type_is_one_line(
    hips: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    good, path = tmp_path / "good.mcap", tmp_path / "bad.mcap"
    record_fake(good, ticks=5)

    def patch(m: Metadata) -> dict[str, str]:
        return {**m.metadata, "hips": hips} if m.name == "hexotica.run" else m.metadata

    _copy(good, path, metadata=patch)
    with pytest.raises(RecordingReadError, match="hips"):
        read_recording(path)
    status, err = _replay(path, capsys)
    assert status == 1
    assert "hips" in err
    assert err.count("\n") == 1


def test_a_cdr_payload_cut_short_is_read_up_to_it_with_a_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    good, path = tmp_path / "good.mcap", tmp_path / "cut.mcap"
    record_fake(good, ticks=20)
    whole = read_recording(good)

    def cut(channel: Channel, m: Message, n: int) -> bytes:
        return m.data[:9] if channel.topic == "/hexotica/legs" and n == 8 else m.data

    _copy(good, path, message=cut)
    back = read_recording(path)
    assert "a /hexotica/legs message (sequence 8) does not decode" in back.damage
    assert back.snapshots == whole.snapshots[:7]
    assert back.run == whole.run
    status, err = _replay(path, capsys)
    assert status == 0
    assert "warning: " in err
    assert "does not decode" in err
    assert "Traceback" not in err


def _chunks(path: Path) -> Iterator[tuple[int, int]]:
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    for index in summary.chunk_indexes:
        yield index.chunk_start_offset, index.chunk_length


def test_a_recording_damaged_in_one_chunk_is_read_up_to_the_damage(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    record_fake(path, ticks=200)
    whole = read_recording(path)
    chunks = list(_chunks(path))
    assert len(chunks) >= 3
    start, length = chunks[len(chunks) // 2]
    data = bytearray(path.read_bytes())
    data[start + length // 2:start + length // 2 + 8] = b"\xa5" * 8
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    back = read_recording(bad)
    assert f"damaged after byte {start}" in back.damage
    assert 0 < len(back.snapshots) < len(whole.snapshots)
    assert back.snapshots == whole.snapshots[:len(back.snapshots)]
    assert back.run == whole.run


# -- item 10: a full disk ----------------------------------------------------------------------


class _Disk(io.RawIOBase):
    """A raw file that takes ``room`` bytes, then fails every write as a full disk does."""

    def __init__(self, room: int) -> None:
        self.room = room
        self.data = bytearray()

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        assert (offset, whence) in ((0, io.SEEK_CUR), (0, io.SEEK_END))  # tell() only
        return len(self.data)

    def write(self, b: Any) -> int:
        if len(self.data) + len(b) > self.room:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.data += bytes(b)
        return len(b)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full")
def test_a_disk_full_from_the_start_fails_on_entry_before_the_run() -> None:
    async def main() -> None:
        async with Recorder(FakeRobot(3), "/dev/full"):
            pytest.fail("the recording started on a full disk")

    with pytest.raises(RecordingError, match="cannot write /dev/full: No space left on device"):
        run_virtual(main())


@pytest.mark.parametrize("buffer", [8192, 1 << 22], ids=["in-the-writer", "in-close"])
def test_a_disk_that_fills_after_the_start_is_one_error_on_exit(
    buffer: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
) -> None:
    # The disk fills up as soon as the start is written: the chunk and the summary fail at
    # the end, in the writer's finish (a small buffer) or only in the file's close (a buffer
    # that takes them all), and again in the close.
    target = tmp_path / "run.mcap"
    disk = _Disk(room=10**9)
    real_open = Path.open

    def open_(self: Path, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        if self != target:
            return real_open(self, mode, *args, **kwargs)
        return io.BufferedWriter(disk, buffer_size=buffer)

    monkeypatch.setattr(Path, "open", open_)
    ran: list[int] = []

    async def main() -> None:
        robot = FakeRobot(3)
        async with Recorder(robot, target):
            disk.room = len(disk.data)  # what the start wrote is on the disk; now it is full
            await robot.run(5)
            ran.append(len(robot.produced))

    with pytest.raises(RecordingError, match="No space left on device") as caught:
        run_virtual(main())
    assert str(caught.value) == f"recording {target} failed: No space left on device"
    assert caught.value.__cause__ is None  # one line: no chained traceback to print
    assert ran == [5]  # the run went on: the robot is not disturbed


def test_hexotica_walk_record_on_a_full_disk_is_one_line_and_fails_early(
    tmp_path: Path,
) -> None:
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full")
    run = subprocess.run(
        [sys.executable, "-m", "hexotica", "walk", "--seconds", "60", "--record", "/dev/full",
         "--plot", str(tmp_path / "walk.png")],
        capture_output=True, text=True, timeout=120, env={**os.environ, "COLUMNS": "200"})
    assert run.returncode == 1
    assert "Traceback" not in run.stderr
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert lines == ["hexotica: walk failed: cannot write /dev/full: No space left on device"]
    assert "0 steps (phases)" in run.stdout  # it failed before walking, not after 60 s
