"""Wire timing: how long frames occupy the line, and how long a slave waits before answering.

Theory of operation
-------------------
One home for the arithmetic that PROTOCOL.md sections 1 and 3 imply, so that the bus master's
deadlines, the robot description's turnaround, the simulated line and the benchmarks' limits
cannot drift apart. Pure arithmetic: no clock, no I/O.

- A byte takes :data:`BITS_PER_BYTE` bit times on the line (8N1: start, 8 data, stop), so
  ``wire_time(n, baud) = n * 10 / baud`` seconds.
- The slave's turnaround (PROTOCOL.md section 3) is ``max(1 ms, 3.5 character times)``:
  :func:`turnaround_s`.
- The longest reply on the wire, :data:`MAX_REPLY_BYTES`, is measured with :func:`encode` on
  every reply a slave can send, not counted by hand: the reply deadline must hold whatever the
  slave answers. (COBS adds one code byte to a frame of under 254 raw bytes whatever it holds,
  so the length does not depend on the field values; it is computed from one of each kind.)
- :data:`DEFAULT_GIVE_UP`: the silence, in seconds, after which the master gives a slave up
  (this project's extension of PROTOCOL.md section 3's "after the last retry"; see
  docs/master.md).
"""

from __future__ import annotations

from hexotica.proto.constants import Instruction, NakReason
from hexotica.proto.framing import Frame, encode
from hexotica.proto.messages import Ack, ErrorRecord, Message, Nak, SndStatus

__all__ = [
    "BITS_PER_BYTE",
    "DEFAULT_GIVE_UP",
    "MAX_REPLY_BYTES",
    "MIN_TURNAROUND",
    "TURNAROUND_CHARS",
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
    """Seconds ``nbytes`` occupy the line at ``baud``."""
    return nbytes * bits_per_byte / baud


def turnaround_s(baud: float) -> float:
    """PROTOCOL.md's slave turnaround at ``baud``: max(1 ms, 3.5 character times), seconds."""
    if not baud > 0:
        raise ValueError(f"baud must be positive, got {baud}")
    return max(MIN_TURNAROUND, TURNAROUND_CHARS * BITS_PER_BYTE / baud)


def wire_bytes(message: Message, *, reply: bool = False, broadcast: bool = False) -> int:
    """Bytes ``message`` takes on the wire in a frame, both delimiters included."""
    addr = 0 if broadcast else 1
    return len(encode(Frame(addr=addr, seq=0, message=message, reply=reply, broadcast=broadcast)))


#: the instructions a slave acknowledges with ACK (REQ_STATUS is answered by SND_STATUS)
_ACKED = (Instruction.MOVE_LEG, Instruction.START_LEG, Instruction.STOP_LEG, Instruction.DIRN,
          Instruction.QUIT)


def _longest_reply() -> int:
    replies: list[Message] = [
        SndStatus(leg=0, via=0, in_pos=False, moving=False, error=ErrorRecord.NONE),
        *(Ack(i) for i in _ACKED),
        *(Nak(i, r) for i in Instruction for r in NakReason),
    ]
    return max(wire_bytes(m, reply=True) for m in replies)


#: wire bytes of the longest reply a slave sends (SND_STATUS), from :func:`encode`
MAX_REPLY_BYTES = _longest_reply()
