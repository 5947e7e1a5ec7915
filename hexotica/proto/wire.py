"""Wire timing: how long frames occupy the line, how long a slave waits before answering, and
when a reply is due.

Theory of operation
-------------------
One home for the arithmetic that PROTOCOL.md sections 1 and 3 imply, so that the bus master's
deadlines, the robot description's turnaround, the simulated line, the hub and the benchmarks'
limits cannot drift apart. Pure arithmetic: no clock, no I/O. :class:`LineTiming` holds one
line's numbers (baud, bits per byte, turnaround) and answers every question of time:

- A byte takes :data:`BITS_PER_BYTE` bit times on the line (8N1: start, 8 data, stop), so
  ``wire_time(n) = n * bits_per_byte / baud`` seconds (:attr:`LineTiming.byte_time` a byte).
- The slave's turnaround (PROTOCOL.md section 3) is ``max(1 ms, 3.5 character times)``:
  :func:`turnaround_s`, unless the robot description sets its own.
- One exchange on the line, request written to reply received, takes
  ``wire(request) + turnaround + wire(reply)`` (:meth:`LineTiming.exchange`): the floor of a
  transaction, and with the longest reply and a margin the master's reply window::

      deadline = t_write + wire(request) + turnaround + wire(MAX_REPLY_BYTES) + margin

- After a missed deadline a late reply that had begun by then ends within one longest reply's
  wire time: :attr:`LineTiming.quiet_gap`.
- The longest reply on the wire, :data:`MAX_REPLY_BYTES`, is measured with :func:`encode` on
  every reply a slave can send (:mod:`hexotica.proto.replies`), not counted by hand: the reply
  deadline must hold whatever the slave answers. (COBS adds one code byte to a frame of under
  254 raw bytes whatever it holds, so the length does not depend on the field values; it is
  computed from one of each kind.)
- :data:`DEFAULT_GIVE_UP`: the silence, in seconds, after which the master gives a slave up
  (this project's extension of PROTOCOL.md section 3's "after the last retry"; see
  docs/master.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hexotica.proto.constants import Instruction, NakReason
from hexotica.proto.framing import Frame, encode
from hexotica.proto.messages import ErrorRecord, Message, Nak, SndStatus
from hexotica.proto.replies import ACKS

__all__ = [
    "BITS_PER_BYTE",
    "DEFAULT_GIVE_UP",
    "MAX_REPLY_BYTES",
    "MIN_TURNAROUND",
    "TURNAROUND_CHARS",
    "LineTiming",
    "turnaround_s",
    "wire_bytes",
    "wire_time",
]

#: bit times one byte takes on the line (8N1: start, 8 data bits, stop)
BITS_PER_BYTE = 10
#: PROTOCOL.md section 3: the turnaround is at least 1 ms ...
MIN_TURNAROUND = 1e-3
#: ... and at least 3.5 character times
TURNAROUND_CHARS = 3.5
#: seconds of silence (no valid reply at all) after which the master gives a slave up
DEFAULT_GIVE_UP = 0.5


def wire_time(nbytes: int, baud: float, bits_per_byte: int = BITS_PER_BYTE) -> float:
    """Seconds ``nbytes`` occupy the line at ``baud`` (:meth:`LineTiming.wire_time`)."""
    return LineTiming(baud, bits_per_byte=bits_per_byte).wire_time(nbytes)


def turnaround_s(baud: float) -> float:
    """PROTOCOL.md's slave turnaround at ``baud``: max(1 ms, 3.5 character times), seconds."""
    if not baud > 0:
        raise ValueError(f"baud must be positive, got {baud}")
    return max(MIN_TURNAROUND, TURNAROUND_CHARS * BITS_PER_BYTE / baud)


def wire_bytes(message: Message, *, reply: bool = False, broadcast: bool = False) -> int:
    """Bytes ``message`` takes on the wire in a frame, both delimiters included."""
    addr = 0 if broadcast else 1
    return len(encode(Frame(addr=addr, seq=0, message=message, reply=reply, broadcast=broadcast)))


def _longest_reply() -> int:
    replies: list[Message] = [
        SndStatus(leg=0, via=0, in_pos=False, moving=False, error=ErrorRecord.NONE),
        *ACKS.values(),
        *(Nak(i, r) for i in Instruction for r in NakReason),
    ]
    return max(wire_bytes(m, reply=True) for m in replies)


#: wire bytes of the longest reply a slave sends (SND_STATUS), from :func:`encode`
MAX_REPLY_BYTES = _longest_reply()


@dataclass(frozen=True, slots=True, init=False)
class LineTiming:
    """The time things take on one line: ``baud``, ``bits_per_byte`` (8N1: 10) and the slave's
    ``turnaround`` (seconds; None: PROTOCOL.md's :func:`turnaround_s` at ``baud``).

    Raises ValueError for a baud that is not positive and finite, a turnaround that is not
    finite and >= 0, or fewer than one bit a byte.
    """

    baud: float
    turnaround: float
    bits_per_byte: int
    #: seconds one byte occupies the line
    byte_time: float = field(repr=False, compare=False)

    def __init__(self, baud: float, turnaround: float | None = None,
                 bits_per_byte: int = BITS_PER_BYTE) -> None:
        if not 0 < baud < math.inf:
            raise ValueError(f"baud must be positive and finite, got {baud}")
        if bits_per_byte < 1:
            raise ValueError(f"bits_per_byte must be at least 1, got {bits_per_byte}")
        if turnaround is None:
            turnaround = turnaround_s(baud)
        elif not (math.isfinite(turnaround) and turnaround >= 0):
            raise ValueError(f"turnaround must be finite and >= 0, got {turnaround}")
        object.__setattr__(self, "baud", baud)
        object.__setattr__(self, "turnaround", turnaround)
        object.__setattr__(self, "bits_per_byte", bits_per_byte)
        object.__setattr__(self, "byte_time", bits_per_byte / baud)

    def wire_time(self, nbytes: int) -> float:
        """Seconds ``nbytes`` occupy the line."""
        return nbytes * self.byte_time

    def exchange(self, request_bytes: int, reply_bytes: int = MAX_REPLY_BYTES) -> float:
        """Seconds from the first byte of a request to the last byte of its reply, when the
        slave answers after exactly its turnaround: the floor of one transaction."""
        return self.wire_time(request_bytes) + self.turnaround + self.wire_time(reply_bytes)

    def reply_window(self, request_bytes: int, margin: float = 0.0) -> float:
        """Seconds from writing a request of ``request_bytes`` to its reply deadline: the
        exchange with the longest reply (whatever the slave answers), plus ``margin``."""
        return self.exchange(request_bytes, MAX_REPLY_BYTES) + margin

    def reply_deadline(self, sent: float, request_bytes: int, margin: float = 0.0) -> float:
        """The absolute deadline of the reply to a request written at ``sent``."""
        return sent + self.reply_window(request_bytes, margin)

    @property
    def quiet_gap(self) -> float:
        """The shortest wait between a missed deadline and a retry: a reply that had begun by
        the deadline has ended."""
        return self.wire_time(MAX_REPLY_BYTES)
