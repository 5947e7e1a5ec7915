"""Read a recording back: :func:`read_recording` -> :class:`Recording` (for ``hexotica replay``).

Theory of operation
-------------------
The reader decodes every message with the ROS 2 decoder of ``mcap-ros2-support`` (the same
one any other tool would use: the file's own schemas, nothing of ours), gathers the
per-snapshot messages by their MCAP ``sequence`` and rebuilds the
:class:`~hexotica.node.telemetry.Snapshot` values (:func:`hexotica.record.codec.snapshot`),
in time order; ``/hexotica/transactions`` become
:class:`~hexotica.node.telemetry.Transaction` values. The metadata the recorder wrote comes
back as plain data: ``run`` (``hexotica.run``: version, start, the robot description) and
``summary`` (``hexotica.summary``: what was written, the last pose, the command's own notes).

A recording whose writer was killed has no summary section: its ``summary`` is empty, and
what the file holds up to its last complete chunk is read (``mcap recover`` repairs it first
if even that fails).
"""

from __future__ import annotations

import bisect
import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from hexotica.errors import HexoticaError
from hexotica.node.telemetry import Snapshot, Transaction, Vec3
from hexotica.proto import ProtocolError
from hexotica.record import codec

_NOT_PER_SNAPSHOT = frozenset({"/robot_description", "/hexotica/transactions",
                               "/hexotica/errors"})


class RecordingReadError(HexoticaError):
    """A file is not a recording this package can read."""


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


def _metadata(reader: Any, name: str) -> dict[str, Any]:
    for record in reader.iter_metadata():
        if record.name == name:
            return {k: json.loads(v) if k not in ("hexotica", "started_utc", "robot") else v
                    for k, v in record.metadata.items()}
    return {}


def read_recording(path: str | Path) -> Recording:
    """Read the recording at ``path``; raises :class:`RecordingReadError` with one line if
    it cannot be read as one."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            run = _metadata(reader, "hexotica.run")
            summary = _metadata(reader, "hexotica.summary")
            urdf = next((a.data.decode() for a in reader.iter_attachments()
                         if a.name == "robot.urdf"), "")
            hips: tuple[Vec3, ...] = tuple(tuple(h) for h in run.get("hips", ()))
            groups: dict[int, dict[str, Any]] = {}
            transactions: list[Transaction] = []
            counts: Counter[str] = Counter()
            for _schema, channel, message, decoded in reader.iter_decoded_messages():
                topic = channel.topic
                counts[topic] += 1
                if topic == "/hexotica/transactions":
                    transactions.append(codec.transaction(decoded))
                elif topic not in _NOT_PER_SNAPSHOT:
                    groups.setdefault(message.sequence, {})[topic] = decoded
    except OSError as exc:
        raise RecordingReadError(f"cannot read {path}: {exc.strerror or exc}") from None
    except (McapError, ProtocolError, ValueError, KeyError, AttributeError, EOFError) as exc:
        raise RecordingReadError(f"{path}: not a hexotica recording ({exc})") from None
    try:
        snapshots = [codec.snapshot(g, hips) for _, g in sorted(groups.items())]
    except (KeyError, ValueError, AttributeError) as exc:
        raise RecordingReadError(f"{path}: a snapshot is incomplete ({exc})") from None
    snapshots.sort(key=lambda s: s.t)
    transactions.sort(key=lambda tx: tx.t)
    return Recording(path=path, snapshots=snapshots, transactions=transactions,
                     summary=summary, run=run, urdf=urdf, messages=dict(counts))
