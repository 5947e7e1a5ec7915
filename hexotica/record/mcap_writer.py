"""Record a robot's run as MCAP: ``async with Recorder(robot, "run.mcap"): ...``.

Theory of operation
-------------------
The recorder is a consumer of the robot's own feeds, :meth:`Robot.telemetry` (one
:class:`~hexotica.node.telemetry.Snapshot` per gait tick, 50 Hz) and
:meth:`Robot.transactions` (every bus transaction): two tasks, started on entry, turn each
value into ROS 2 messages (:mod:`hexotica.record.codec`, CDR bytes from
:mod:`hexotica.record.cdr`) and hand them to the ``mcap`` package's writer. Nothing runs on
the 1 kHz path; each feed has its own bounded queue in the robot, so a recorder that falls
behind loses snapshots (the summary counts what was written), never slows the robot.

Every message is stamped in wall-clock time, nanoseconds since the epoch, as ``ros2 bag``
writes them: ``log_time`` = ``publish_time`` = ``header.stamp`` = ``origin_ns`` + the
snapshot's or transaction's ``t`` (seconds since the robot started, on the robot's loop clock;
virtual time in a simulation) in nanoseconds, where ``origin_ns`` is the wall clock at run
time 0, taken once on entry (so the stamps keep the run's own spacing, on virtual time too).
The run time itself stays in the messages (``/hexotica/state.t``, ``/hexotica/transactions.t``)
and ``origin_ns`` in the run metadata. The per-snapshot messages share the MCAP ``sequence``
(the snapshot's number, from 1), so a reader puts the snapshot back together. Each channel
carries rosbag2's ``offered_qos_profiles`` metadata (:attr:`Topic.qos
<hexotica.record.schemas.Topic.qos>`): transient local for ``/tf_static`` and
``/robot_description``, reliable and volatile for the rest.

On entry the recorder writes the ``hexotica.run`` metadata (version, wall-clock start, the
robot description as data and as its TOML text, the hips), the URDF as an attachment and on
``/robot_description``, and flushes them: a file that cannot take them (a full disk) fails
the entry with :class:`RecordingError`, before the run. On exit it lets the feeds' queues
drain, records the robot's snapshot of that moment (so the last pose is the robot's final
odometry), writes the ``hexotica.summary`` metadata (messages per topic, snapshots and
transactions written, the last pose and bus figures, and whatever the command added with
:meth:`Recorder.note`) and closes the file. A recording cut short (the process killed) has
no summary; the reader reads it up to the damage.

A failure to write later (the disk filling up) stops the recording and is raised on exit as
one :class:`RecordingError` (a failing close included); the robot is not disturbed.
"""

from __future__ import annotations

import asyncio
import datetime
import json
import time
import tomllib
from collections import Counter
from collections.abc import AsyncIterator, Callable
from importlib import resources
from pathlib import Path
from time import process_time
from types import TracebackType
from typing import IO, Any, Protocol

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

import hexotica
from hexotica.control import description
from hexotica.control.body import Twist
from hexotica.control.description import RobotDescription
from hexotica.control.odometry import BodyTwists
from hexotica.errors import HexoticaError
from hexotica.node.telemetry import BusFigures, Snapshot, Transaction, as_dict
from hexotica.record import codec
from hexotica.record.cdr import Encoder, encoder
from hexotica.record.schemas import TOPIC, definition
from hexotica.record.urdf import chain, urdf

#: MCAP chunk size: small enough that compressing one (zstd) is a short stall on the loop
CHUNK_SIZE = 256 * 1024
#: how many loop passes to give the feeds' queues to drain on exit
_DRAIN_PASSES = 20
#: how long (loop time, s) exit waits for the transaction in flight to be reported
SETTLE = 0.5


class RecordingError(HexoticaError):
    """A recording could not be opened or written."""


class Recordable(Protocol):
    """What the recorder uses of :class:`hexotica.Robot`."""

    @property
    def desc(self) -> RobotDescription: ...

    def telemetry(self) -> AsyncIterator[Snapshot]: ...

    def transactions(self) -> AsyncIterator[Transaction]: ...

    def snapshot(self) -> Snapshot: ...

    @property
    def stats(self) -> BusFigures: ...


def _description_text(desc: RobotDescription) -> str | None:
    """The TOML text ``desc`` was loaded from, if it can still be found and still says the
    same (so a replay can load the very description); None otherwise."""
    try:
        path = Path(desc.source)
        if path.is_file():
            text = path.read_text("utf-8")
        else:
            text = resources.files("hexotica").joinpath("data/robot.toml").read_text("utf-8")
        same = description.parse(tomllib.loads(text), desc.source) == desc
    except (OSError, ValueError, HexoticaError):
        return None
    return text if same else None


def _plain(twist: Twist | None) -> dict[str, Any] | None:
    return None if twist is None else as_dict(twist)


class Recorder:
    """Records ``robot`` to the MCAP file ``path`` while the ``async with`` block runs."""

    def __init__(self, robot: Recordable, path: str | Path, *,
                 compression: CompressionType = CompressionType.ZSTD,
                 wall_clock: Callable[[], int] = time.time_ns) -> None:
        """``wall_clock`` gives the wall-clock ns since the epoch (the stamps' origin)."""
        self._robot = robot
        self._wall_clock = wall_clock
        #: the wall clock (ns since the epoch) at run time 0, taken on entry
        self.origin_ns = 0
        self.path = Path(path)
        self._compression = compression
        self._file: IO[bytes] | None = None
        self._writer: Writer | None = None
        self._channels: dict[str, tuple[int, Encoder]] = {}
        self._chain = chain(robot.desc)
        self._joints = {j.name: j for j in self._chain}
        self._tasks: list[asyncio.Task[None]] = []
        self._last: Snapshot | None = None
        #: the body's twist measured from the snapshots recorded (/hexotica/twist/*)
        self._twists = BodyTwists()
        self._requests_at_start = 0
        self._failure: BaseException | None = None
        self._notes: dict[str, Any] = {}
        #: messages written, by topic
        self.counts: Counter[str] = Counter()
        #: snapshots and transactions written
        self.snapshots = 0
        self.transactions = 0
        #: CPU seconds spent turning values into messages and writing them
        self.busy = 0.0

    # -- lifecycle ---------------------------------------------------------------------

    async def __aenter__(self) -> Recorder:
        try:
            self._file = self.path.open("wb")
            self._writer = Writer(self._file, chunk_size=CHUNK_SIZE,
                                  compression=self._compression)
            self._writer.start(profile="ros2", library=f"hexotica {hexotica.__version__}")
            self._file.flush()
        except OSError as exc:
            self._close_file()
            raise RecordingError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        self._tasks = [asyncio.create_task(self._pump_snapshots(), name="record-telemetry"),
                       asyncio.create_task(self._pump_transactions(), name="record-bus")]
        # One pass of the loop: the pumps subscribe to the feeds. What the robot does from
        # here on is recorded, so the figures at the start are taken now.
        await asyncio.sleep(0)
        try:
            self._start(self._robot.snapshot())
            self._file.flush()  # the first write: a full disk fails here, before the run
        except OSError as exc:
            for task in self._tasks:
                task.cancel()
            await asyncio.wait(self._tasks)
            self._close_file()
            raise RecordingError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        return self

    async def __aexit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                        tb: TracebackType | None) -> None:
        # The robot as the recording ends, taken with the pumps caught up and stopped at once
        # after (no await between): what the file holds is what this snapshot counts.
        now = await self._drain()
        for task in self._tasks:
            task.cancel()
        if self._tasks:
            await asyncio.wait(self._tasks)
        for task in self._tasks:  # a pump's own failure is in _failure; anything else is a bug
            if not task.cancelled() and (bug := task.exception()) is not None:
                self._close_file()
                raise bug
        try:
            if self._failure is None:
                if self._last is None or now.t > self._last.t:
                    self._write_snapshot(now)
                self._finish(now)
        except OSError as failure:
            self._failure = failure
        finally:
            self._close_file()
        if self._failure is not None and kind is None:
            err = self._failure
            reason = err.strerror if isinstance(err, OSError) and err.strerror else err
            raise RecordingError(f"recording {self.path} failed: {reason}") from None

    def note(self, **data: Any) -> None:
        """Add ``data`` (plain, JSON-ready values) to the summary written on exit."""
        self._notes.update(data)

    # -- the feeds ---------------------------------------------------------------------

    async def _drain(self) -> Snapshot:
        # A feed with queued values hands them over without suspending, so a pump that did
        # not advance during one pass of the loop has caught up. A transaction is reported
        # when it ends, so one may be in flight: wait (briefly) until every request the
        # master counted since the start has been recorded, so the summary's figures and the
        # file agree.
        loop = asyncio.get_running_loop()
        deadline = loop.time() + SETTLE
        while True:
            for _ in range(_DRAIN_PASSES):
                before = (self.snapshots, self.transactions)
                await asyncio.sleep(0)
                if (self.snapshots, self.transactions) == before:
                    break
            made = self._robot.stats.requests - self._requests_at_start
            if self._failure is not None or made <= self.transactions or loop.time() >= deadline:
                return self._robot.snapshot()
            await asyncio.sleep(0.001)

    async def _pump_snapshots(self) -> None:
        try:
            async for s in self._robot.telemetry():
                t0 = process_time()
                self._write_snapshot(s)
                self.busy += process_time() - t0
        except (OSError, ValueError) as exc:  # ValueError: the file closed under us
            self._failure = exc

    async def _pump_transactions(self) -> None:
        try:
            async for tx in self._robot.transactions():
                t0 = process_time()
                self._write("/hexotica/transactions",
                            codec.transaction_message(tx, self.origin_ns),
                            codec.time_ns(tx.t, self.origin_ns), self.transactions + 1)
                self.transactions += 1
                self.busy += process_time() - t0
        except (OSError, ValueError) as exc:
            self._failure = exc

    # -- writing -----------------------------------------------------------------------

    def _write(self, topic: str, message: dict[str, Any], ns: int, sequence: int) -> None:
        assert self._writer is not None
        channel = self._channels.get(topic)
        if channel is None:
            spec = TOPIC[topic]
            kind = spec.type
            schema = self._writer.register_schema(kind, SchemaEncoding.ROS2,
                                                  definition(kind).encode())
            ident = self._writer.register_channel(
                topic, MessageEncoding.CDR, schema,
                metadata={"offered_qos_profiles": spec.qos})
            channel = self._channels[topic] = (ident, encoder(kind))
        self._writer.add_message(channel[0], log_time=ns, data=channel[1](message),
                                 publish_time=ns, sequence=sequence)
        self.counts[topic] += 1

    def _write_snapshot(self, s: Snapshot) -> None:
        ns = codec.time_ns(s.t, self.origin_ns)
        sequence = self.snapshots + 1
        tw = self._twists
        tw.feed(s.t, s.pose, None if s.sim is None else s.sim.pose)
        for topic, message in codec.snapshot_messages(s, self._last, self._joints,
                                                      self.origin_ns, (tw.measured, tw.truth)):
            self._write(topic, message, ns, sequence)
        self._last = s
        self.snapshots += 1

    def _start(self, now: Snapshot) -> None:
        assert self._writer is not None
        self._requests_at_start = now.bus.requests
        self.origin_ns = self._wall_clock() - codec.time_ns(now.t)
        desc = self._robot.desc
        text = urdf(desc)
        hips = [list(h) for h in now.hips]
        self._writer.add_metadata("hexotica.run", {
            "t_start": json.dumps(now.t),
            "origin_ns": json.dumps(self.origin_ns),
            "bus_at_start": json.dumps(as_dict(now.bus)),
            "hexotica": hexotica.__version__,
            "started_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "robot": desc.source,
            "hips": json.dumps(hips),
            "description": json.dumps(as_dict(desc)),
            "robot_toml": json.dumps(_description_text(desc)),
        })
        ns = codec.time_ns(now.t, self.origin_ns)
        self._writer.add_attachment(ns, ns, "robot.urdf", "application/xml", text.encode())
        self._write("/robot_description", {"data": text}, ns, 0)
        self._write("/tf_static", codec.static_transforms(self._chain, now.t, self.origin_ns),
                    ns, 0)

    def _finish(self, now: Snapshot) -> None:
        assert self._writer is not None
        last = self._last
        summary: dict[str, Any] = {
            "snapshots": self.snapshots,
            "transactions": self.transactions,
            "messages": dict(sorted(self.counts.items())),
            "simulated": last is not None and last.sim is not None,
            "writing_s": round(self.busy, 6),
        }
        if last is not None:
            summary |= {"t_end": last.t, "gait": last.gait, "steps": last.steps,
                        "cycles": last.cycles, "odometry": as_dict(last.pose)}
            if last.sim is not None:
                summary["truth"] = as_dict(last.sim.pose)
            summary["twist"] = {"command": as_dict(last.command),
                                "measured": _plain(self._twists.measured),
                                "truth": _plain(self._twists.truth)}
        summary["bus"] = as_dict(now.bus)  # the figures the transactions recorded add up to
        summary |= self._notes
        self._writer.add_metadata("hexotica.summary",
                                  {k: json.dumps(v) for k, v in summary.items()})
        self._writer.finish()  # type: ignore[no-untyped-call]

    def _close_file(self) -> None:
        # Closing flushes what is buffered: a full disk can fail it (the file is closed all
        # the same). The first failure is the one reported.
        if self._file is not None:
            file, self._file = self._file, None
            try:
                file.close()
            except OSError as exc:
                if self._failure is None:
                    self._failure = exc
