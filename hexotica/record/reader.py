"""Read a recording back: :func:`read_recording` -> :class:`Recording` (for ``hexotica replay``).

Theory of operation
-------------------
The reader goes through the file once, record by record (so a file cut short is read up to
the damage), decodes every message with the ROS 2 decoder of ``mcap-ros2-support`` (the
file's own schemas, nothing of ours), gathers the
per-snapshot messages by their MCAP ``sequence`` and rebuilds the
:class:`~hexotica.node.telemetry.Snapshot` values (:func:`hexotica.record.codec.snapshot`),
in time order; ``/hexotica/transactions`` become
:class:`~hexotica.node.telemetry.Transaction` values. The metadata the recorder wrote comes
back as plain data: ``run`` (``hexotica.run``: version, start, the robot description; ``desc``
is that description loaded again) and
``summary`` (``hexotica.summary``: what was written, the last pose, the command's own notes).

A recording whose writer was killed has no summary: its ``summary`` is empty, and what the
file holds up to its last complete chunk is read. Damage anywhere (a chunk whose CRC or
compression fails, a record cut short, a message that does not decode) ends the reading
there: what came before is kept and :attr:`Recording.damage` says where and why (``hexotica
replay`` prints it as a warning); only damage before the run metadata rejects the file.

Everything else wrong is one :class:`RecordingReadError` line, never a traceback: a file
that is not MCAP, a channel of ours whose type is not the one we record (another program's
``/tf`` or ``/hexotica/state``), a channel that is not ROS 2, run metadata whose values are
not what the recorder writes. Topics that are not ours are skipped. Stamps are not read
back: the run time is in the messages (``/hexotica/state.t``, ``/hexotica/transactions.t``),
so recordings stamped from 0 (before stamps were wall-clock time) read the same.
"""

from __future__ import annotations

import bisect
import json
import struct
import tomllib
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import EndOfFile, McapError
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from zstandard import ZstdError

from hexotica.control import description
from hexotica.control.body import Twist
from hexotica.control.description import RobotDescription
from hexotica.errors import HexoticaError
from hexotica.node.telemetry import Snapshot, Transaction, Vec3
from hexotica.proto import ProtocolError
from hexotica.record import codec
from hexotica.record.schemas import TOPIC, TOPICS

_NOT_PER_SNAPSHOT = frozenset({"/robot_description", "/tf_static",
                               "/hexotica/transactions", "/hexotica/errors"})
_REQUIRED = frozenset({"/hexotica/state", "/hexotica/bus", "/hexotica/legs", "/cmd_vel",
                       "/hexotica/pose/odometry", "/hexotica/feet/commanded"})
#: per-snapshot topics a recording made before them does not have (not required of a snapshot)
_LATER = frozenset({"/hexotica/twist/measured", "/hexotica/twist/truth"})
_SIM = frozenset(t.name for t in TOPICS
                 if t.sim_only and t.name != "/hexotica/errors" and t.name not in _LATER)
#: what the record stream raises on bytes that are not what they should be
_DAMAGE = (McapError, EndOfFile, struct.error, ZstdError, RuntimeError, ValueError, KeyError,
           IndexError, OverflowError)


class RecordingReadError(HexoticaError):
    """A file is not a recording this package can read."""


@dataclass(frozen=True, slots=True)
class TwistSample:
    """The body twist recorded with the snapshot of time ``t`` (s): ``measured`` from the
    odometry, ``truth`` from the simulation (``/hexotica/twist/*``; body frame, m/s and
    rad/s); each None while not measured, ``truth`` None without a simulation."""

    t: float
    measured: Twist | None
    truth: Twist | None


@dataclass(frozen=True)
class Recording:
    """A recording read back. ``snapshots`` and ``transactions`` are in time order."""

    path: Path
    snapshots: list[Snapshot]
    transactions: list[Transaction]
    #: ``hexotica.summary`` (empty if the file has no summary section)
    summary: dict[str, Any]
    #: ``hexotica.run``: hexotica version, started_utc, robot (its source), hips, description
    run: dict[str, Any]
    #: the URDF recorded with the run ("" if none)
    urdf: str
    #: messages in the file, by topic
    messages: dict[str, int] = field(default_factory=dict)
    #: the robot description recorded with the run (None if the recording has none)
    desc: RobotDescription | None = None
    #: where the file is damaged and why ("" if it is whole); what came before was read
    damage: str = ""
    #: the measured body twist of each snapshot, in time order (none in a recording made
    #: before ``/hexotica/twist/measured`` was recorded)
    twists: list[TwistSample] = field(default_factory=list)
    _times: list[float] = field(default_factory=list, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._times.extend(s.t for s in self.snapshots)

    @property
    def start(self) -> float:
        """The first snapshot's time (s), 0 if none."""
        return self._times[0] if self._times else 0.0

    @property
    def end(self) -> float:
        """The last snapshot's time (s), 0 if none."""
        return self._times[-1] if self._times else 0.0

    def at(self, t: float) -> Snapshot:
        """The last snapshot at or before ``t`` (the first one before the start); raises
        LookupError if the recording has none."""
        if not self.snapshots:
            raise LookupError(f"{self.path} holds no snapshot")
        return self.snapshots[max(0, bisect.bisect_right(self._times, t) - 1)]


_PLAIN_TEXT = frozenset({"hexotica", "started_utc", "robot"})


def _values(name: str, metadata: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in metadata.items():
        try:
            out[k] = v if k in _PLAIN_TEXT else json.loads(v)
        except ValueError:
            raise McapError(f"{name} {k} is not JSON") from None
    return out


def _check_channel(record: Channel, schema: Schema | None) -> None:
    """A channel of ours must have our type: a message of another would not decode as ours."""
    spec = TOPIC.get(record.topic)
    kind = None if schema is None else schema.name
    if spec is not None and kind != spec.type:
        raise McapError(f"{record.topic} is {kind or 'schemaless'}, expected {spec.type}")


def read_recording(path: str | Path) -> Recording:
    """Read the recording at ``path``; raises :class:`RecordingReadError` with one line if
    it cannot be read as one."""
    path = Path(path)
    run: dict[str, Any] = {}
    summary: dict[str, Any] = {}
    urdf = ""
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple[str, Callable[[bytes], Any]]] = {}
    groups: dict[int, dict[str, Any]] = {}
    transactions: list[Transaction] = []
    counts: Counter[str] = Counter()
    factory = DecoderFactory()
    damage = ""
    try:
        with path.open("rb") as f:
            records = StreamReader(f, validate_crcs=True).records
            while True:
                at = f.tell()
                try:
                    record = next(records)
                except StopIteration:
                    break
                except _DAMAGE as exc:
                    if not run:  # nothing of ours before the damage
                        raise McapError(_reason(exc)) from None
                    damage = f"damaged after byte {at}: {_reason(exc)}"
                    break  # keep what came before
                if isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None:
                        continue  # a topic that is not ours
                    topic, decode = channel
                    try:
                        if topic == "/hexotica/transactions":
                            tx = codec.transaction(decode(record.data))
                        else:
                            message = decode(record.data)
                    except (*_DAMAGE, ProtocolError, AttributeError, TypeError) as exc:
                        damage = (f"a {topic} message (sequence {record.sequence}) does not "
                                  f"decode: {_reason(exc)}")
                        break
                    counts[topic] += 1
                    if topic == "/hexotica/transactions":
                        transactions.append(tx)
                    elif topic not in _NOT_PER_SNAPSHOT:
                        groups.setdefault(record.sequence, {})[topic] = message
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel) and record.id not in channels:
                    if record.topic not in TOPIC:
                        continue
                    schema = schemas.get(record.schema_id)
                    _check_channel(record, schema)
                    decoder = factory.decoder_for(record.message_encoding, schema)
                    if decoder is None:
                        raise McapError(f"{record.topic} is not ROS 2 (CDR with a ros2msg schema)")
                    channels[record.id] = (record.topic, decoder)
                elif isinstance(record, Metadata) and record.name == "hexotica.run":
                    run = _values(record.name, record.metadata)
                elif isinstance(record, Metadata) and record.name == "hexotica.summary":
                    summary = _values(record.name, record.metadata)
                elif isinstance(record, Attachment) and record.name == "robot.urdf":
                    urdf = record.data.decode(errors="replace")
    except OSError as exc:
        raise RecordingReadError(f"cannot read {path}: {exc.strerror or exc}") from None
    except (McapError, ProtocolError, ValueError, KeyError, AttributeError, TypeError) as exc:
        raise RecordingReadError(f"{path}: not a hexotica recording ({_reason(exc)})") from None
    try:
        hips: tuple[Vec3, ...] = tuple((float(x), float(y), float(z))
                                       for x, y, z in run.get("hips", ()))
    except (TypeError, ValueError) as exc:
        raise RecordingReadError(f"{path}: hexotica.run hips is not a list of (x, y, z) "
                                 f"points ({_reason(exc)})") from None
    # a snapshot cut in two by the damage (or the end of a truncated file) is left out
    simulated = any(g.keys() & _SIM for g in groups.values())
    whole = [g for _, g in sorted(groups.items())
             if g.keys() >= _REQUIRED and (not simulated or g.keys() >= _SIM)]
    try:
        snapshots = [codec.snapshot(g, hips) for g in whole]
        measured = [codec.twists(g) for g in whole]
    except (ValueError, KeyError, IndexError, AttributeError, TypeError) as exc:
        raise RecordingReadError(f"{path}: not a hexotica recording (a snapshot does not "
                                 f"read back: {_reason(exc)})") from None
    twists = sorted((TwistSample(s.t, *tw) for s, tw in zip(snapshots, measured, strict=True)
                     if tw is not None), key=lambda tw: tw.t)
    snapshots.sort(key=lambda s: s.t)
    transactions.sort(key=lambda tx: tx.t)
    return Recording(path=path, snapshots=snapshots, transactions=transactions,
                     summary=summary, run=run, urdf=urdf, messages=dict(counts),
                     desc=_description(run, path), damage=damage, twists=twists)


def _reason(exc: BaseException) -> str:
    """What went wrong, in words: ours as they are, another library's with its error's name."""
    text = str(exc)
    if type(exc) is McapError and text:  # raised here, already in words
        return text
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _description(run: dict[str, Any], path: Path) -> RobotDescription | None:
    text = run.get("robot_toml")
    if not isinstance(text, str):
        return None
    try:
        return description.parse(tomllib.loads(text), str(run.get("robot", path)))
    except (tomllib.TOMLDecodeError, HexoticaError):
        return None
