"""The Hexotica bus protocol (PROTOCOL.md, version 1): bytes in, typed frames out.

Pure and synchronous: no I/O, no clock, no logging. The layout lives once, in construct
schemas (:mod:`hexotica.proto.schema`); the fast codec (:mod:`hexotica.proto.framing`) is
derived from them at import, and a slow reference codec (:mod:`hexotica.proto.reference`)
runs construct itself for the tests to compare against. Choices that PROTOCOL.md leaves open
are written down in docs/protocol.md.

    >>> from hexotica.proto import Decoder, Frame, MoveLeg, encode
    >>> wire = encode(Frame(addr=3, seq=7, message=MoveLeg(leg=1, via=2, speed=100)))
    >>> Decoder().feed(wire)[0].message
    MoveLeg(leg=1, via=2, speed=100)
"""

from hexotica.proto.constants import (
    ALL_LEGS,
    MAX_PAYLOAD,
    DropReason,
    ErrorCode,
    Instruction,
    NakReason,
    Severity,
)
from hexotica.proto.errors import LocalProtocolError, ProtocolError, RemoteProtocolError
from hexotica.proto.framing import (
    MAX_WIRE_RUN,
    Decoder,
    DecoderStats,
    Frame,
    decode,
    decode_piece,
    encode,
)
from hexotica.proto.messages import (
    ALPHA_MAX,
    MAX_SPEED,
    Ack,
    Dirn,
    ErrorRecord,
    Invalid,
    Message,
    MoveLeg,
    Nak,
    Quit,
    ReqStatus,
    SndStatus,
    StartLeg,
    StopLeg,
)

__all__ = [
    "ALL_LEGS",
    "ALPHA_MAX",
    "MAX_PAYLOAD",
    "MAX_SPEED",
    "MAX_WIRE_RUN",
    "Ack",
    "Decoder",
    "DecoderStats",
    "Dirn",
    "DropReason",
    "ErrorCode",
    "ErrorRecord",
    "Frame",
    "Instruction",
    "Invalid",
    "LocalProtocolError",
    "Message",
    "MoveLeg",
    "Nak",
    "NakReason",
    "ProtocolError",
    "Quit",
    "RemoteProtocolError",
    "ReqStatus",
    "Severity",
    "SndStatus",
    "StartLeg",
    "StopLeg",
    "decode",
    "decode_piece",
    "encode",
]
