"""Frames on the wire: ``encode`` and the streaming, sans-IO ``Decoder``.

Theory of operation
-------------------
``wire := 0x00 || COBS(raw) || 0x00`` with ``raw := ctl addr seq len payload crc_hi crc_lo``
(PROTOCOL.md section 1). COBS guarantees that 0x00 occurs only as a delimiter, so the decoder
splits its input on 0x00 and judges every piece on its own: damage to one frame can never
reach another, and resynchronisation is immediate at the next delimiter.

A piece is checked in the order in which each check can be trusted: COBS, the length byte
against the bytes present, the CRC (until it passes no header bit means anything), then the
``ctl`` bits and the address. Failing any of these drops the piece and counts a
:class:`~hexotica.proto.DropReason`. A piece that survives is a real frame from a real sender,
so its payload is judged at the message layer: a message that is not valid still comes out, as
``Frame(message=Invalid(instruction, reason))``, so that a slave can NAK it.

How a payload is recognised (the choices PROTOCOL.md leaves to us, see docs/protocol.md):

* request (RSP clear): ``payload[0]`` selects the message; SND_STATUS or an unknown byte there
  is ``Invalid(UNKNOWN_INSTRUCTION)``;
* reply with the NAK bit: always a :class:`Nak`, whatever its instruction byte;
* reply without it: instruction SND_STATUS means :class:`SndStatus`, anything else :class:`Ack`.

Everything after the CRC (the ctl checks, the address, recognising and checking the message,
building the frame) is one call into a table indexed by the ``ctl`` and instruction bytes,
whose functions :mod:`hexotica.proto.decoders` generates at import from the derived layouts
and checks there against the validating constructors.

The CRC check runs the CRC over ``raw`` *including* its two CRC bytes: for a CRC without final
XOR, sent most significant byte first, the result is 0 exactly when the CRC matches.

The decoder keeps at most one frame's worth of bytes (:data:`MAX_WIRE_RUN`) between calls.
A longer run without 0x00 is counted once as OVERFLOW and discarded up to the next 0x00. Work
per call is linear in the bytes given: one ``split``, and per piece a bounded amount of C work
(COBS, CRC, ``struct``) plus a fixed number of Python steps. The same bytes yield the same
frames and the same counters however they are cut into calls; a call that holds exactly one
whole frame (the common read) skips the general loop, with the same result, and the same bytes
object fed to the next decoder (a bus's listeners all get the one delivery) is not decoded again.
"""

from __future__ import annotations

import binascii
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from cobs import cobs

from hexotica.proto import decoders
from hexotica.proto import schema as sc
from hexotica.proto.constants import MAX_PAYLOAD, VERSION, DropReason
from hexotica.proto.errors import LocalProtocolError, RemoteProtocolError
from hexotica.proto.messages import (
    REPLIES,
    REQUESTS,
    Invalid,
    Message,
    Nak,
    broadcastable,
)

_cobs_encode = cobs.encode
_cobs_decode = cobs.decode
_CobsError = cobs.DecodeError
_crc = binascii.crc_hqx

_HEADER = sc.HEADER_LAYOUT
_ADDRS = _HEADER.fields[_HEADER.index("addr")].valids
_SEQS = _HEADER.fields[_HEADER.index("seq")].valids
#: what Frame.message may be: a message class (Invalid only comes from the decoder)
_MESSAGE_CLASSES = frozenset((*REQUESTS.values(), *REPLIES, Invalid))
_LENGTHS = _HEADER.fields[_HEADER.index("length")].valids
_OVERHEAD = _HEADER.size + sc.CRC_STRUCT.size
#: Longest run of non-zero bytes a valid frame can produce: COBS adds one byte per 254.
MAX_WIRE_RUN = cobs.max_encoded_length(_OVERHEAD + MAX_PAYLOAD)


def _ctl_tables() -> tuple[
    list[DropReason | tuple[bool, bool, bool]], dict[tuple[bool, bool, bool], int]
]:
    # What each of the 256 ctl bytes means, by parsing it with the CTL BitStruct; and the byte
    # for each flag combination, by building it. The bit layout stays construct's alone.
    meaning: list[DropReason | tuple[bool, bool, bool]] = []
    for byte in range(256):
        c = sc.CTL.parse(bytes([byte]))
        if c.version != VERSION:
            meaning.append(DropReason.VERSION)
        elif c.reserved:
            meaning.append(DropReason.RESERVED)
        elif (c.reply and c.broadcast) or (c.nak and not c.reply):
            meaning.append(DropReason.FLAGS)
        else:
            meaning.append((c.reply, c.broadcast, c.nak))
    build = {
        (r, b, n): sc.CTL.build(
            {"version": VERSION, "reply": r, "broadcast": b, "nak": n, "reserved": 0}
        )[0]
        for r in (False, True)
        for b in (False, True)
        for n in (False, True)
    }
    return meaning, build


_CTL_MEANING, _CTL_BYTE = _ctl_tables()


@dataclass(frozen=True, slots=True)
class Frame:
    """One frame: who (``addr``), which transaction (``seq``), and the message.

    ``reply`` is the RSP bit (slave to master), ``broadcast`` the BCAST bit (a request to every
    slave, addr 0). The NAK bit is not a field: it is set exactly when ``message`` is a
    :class:`Nak`. Construction checks the combinations PROTOCOL.md allows and raises
    :class:`LocalProtocolError` otherwise; ``Invalid`` messages (from the decoder) pass.
    """

    addr: int
    seq: int
    message: Message
    reply: bool = False
    broadcast: bool = False

    def __post_init__(self) -> None:
        # type() first: 1.0 and True are "in range(256)", and would fail in struct.pack later.
        for name, value in (("addr", self.addr), ("seq", self.seq)):
            if not isinstance(value, int) or type(value) is bool:
                raise LocalProtocolError(
                    f"Frame.{name} must be an integer 0..255, got {type(value).__name__} {value!r}"
                )
            if value not in (_ADDRS if name == "addr" else _SEQS):
                raise LocalProtocolError(f"Frame.{name} must be in 0..255, got {value!r}")
        kind = type(self.message)
        if kind not in _MESSAGE_CLASSES:
            raise LocalProtocolError(
                "Frame.message must be a message (MoveLeg, StartLeg, StopLeg, ReqStatus, Dirn,"
                f" Quit, SndStatus, Ack, Nak or Invalid), got {type(self.message).__name__}"
                f" {self.message!r}"
            )
        if self.reply and self.broadcast:
            raise LocalProtocolError("a frame cannot be both a reply and a broadcast")
        if self.broadcast:
            if self.addr != 0:
                raise LocalProtocolError(f"a broadcast goes to addr 0, got {self.addr}")
            if kind is not Invalid and not broadcastable(self.message):
                raise LocalProtocolError(
                    "only STOP_LEG and DIRN for ALL_LEGS, and QUIT, may be broadcast;"
                    f" got {self.message!r}"
                )
        elif self.addr == 0:
            raise LocalProtocolError(
                "addr 0 is the master: a request or reply needs a slave addr 1..255"
            )
        elif kind is not Invalid and (kind in REPLIES) != self.reply:
            side = "a reply (Ack, Nak, SndStatus)" if self.reply else "a request"
            raise LocalProtocolError(f"{kind.__name__} cannot be sent as {side}")

    @property
    def nak(self) -> bool:
        """The ``ctl`` NAK bit."""
        return type(self.message) is Nak


def encode(frame: Frame) -> bytes:
    """The whole wire form of ``frame``: ``0x00 + COBS(raw) + 0x00``."""
    message = frame.message
    if type(message) is Invalid:
        raise LocalProtocolError(
            "Invalid is what the decoder could not accept; it cannot be encoded"
        )
    wire = message._wire  # type: ignore[union-attr]
    ctl = _CTL_BYTE[frame.reply, frame.broadcast, type(message) is Nak]
    pack, length = _PACK[type(message)]
    raw = pack(ctl, frame.addr, frame.seq, length, *wire)
    stuffed: bytes = _cobs_encode(raw + _CRC_PACK(_crc(raw, 0xFFFF)))
    return b"\0" + stuffed + b"\0"


def _packers() -> dict[type, tuple[Callable[..., bytes], int]]:
    # header + payload in one struct per message class, formats concatenated from the schemas
    return {
        cls: (struct.Struct(_HEADER.format + cls.LAYOUT.format[1:]).pack, cls.LAYOUT.size)
        for cls in (*REQUESTS.values(), *REPLIES)
    }


_PACK = _packers()
_CRC_PACK = sc.CRC_STRUCT.pack
# Header fields are one byte each (decoders.table refuses others): a field's index is its offset.
_LENGTH_AT = _HEADER.index("length")
_CTL_AT = _HEADER.index("ctl")
_INSTRUCTION_AT = _HEADER.size
#: the generated decoders (their sources in ``GENERATED.sources``) and the interned messages
GENERATED = decoders.table(Frame, _HEADER, _OVERHEAD, _CTL_MEANING)
_JUDGE = GENERATED.judge
decoders.self_check(Frame, _HEADER, _OVERHEAD, _CTL_MEANING, _JUDGE)


def decode_piece(piece: bytes) -> Frame | DropReason:
    """Judge the bytes between two delimiters: a frame, or why it was dropped. Never raises."""
    if len(piece) > MAX_WIRE_RUN:
        return DropReason.OVERFLOW
    try:
        raw: bytes = _cobs_decode(piece)
    except _CobsError:
        return DropReason.COBS
    size = len(raw)
    if size <= _OVERHEAD or raw[_LENGTH_AT] not in _LENGTHS or size != raw[_LENGTH_AT] + _OVERHEAD:
        return DropReason.LENGTH
    if _crc(raw, 0xFFFF):
        return DropReason.CRC
    # ctl and instruction select a generated judge: the ctl checks, the address, the message.
    result: Frame | DropReason = _JUDGE[raw[_CTL_AT]][raw[_INSTRUCTION_AT]](raw)
    return result


def decode(wire: bytes) -> Frame:
    """Strictly decode one whole frame (delimiters optional); for tests and tools.

    Raises :class:`RemoteProtocolError` naming the drop reason, or if ``wire`` holds other than
    exactly one frame. An invalid message is not an error here: it decodes to ``Invalid``.
    """
    pieces = [p for p in bytes(wire).split(b"\0") if p]
    if len(pieces) != 1:
        raise RemoteProtocolError(f"expected one frame, found {len(pieces)} delimited pieces")
    result = decode_piece(pieces[0])
    if isinstance(result, DropReason):
        raise RemoteProtocolError(f"frame dropped: {result.value}")
    return result


@dataclass
class DecoderStats:
    """What a :class:`Decoder` has seen. ``frames`` counts valid messages delivered,
    ``invalid`` the frames delivered as :class:`Invalid`, ``dropped`` framing failures."""

    frames: int = 0
    invalid: int = 0
    dropped: dict[DropReason, int] = field(default_factory=lambda: dict.fromkeys(DropReason, 0))

    @property
    def total_dropped(self) -> int:
        return sum(self.dropped.values())


#: Decoder.feed splits at most this many bytes at once (a bound on its temporary memory)
_FEED_CHUNK = 1 << 16

#: the last chunk that held exactly one whole frame and what it decoded to, as one pair (so
#: that a decoder on another thread never sees one's bytes with the other's result). A bus
#: hands the same bytes object to every listener (the simulated bus does, to each drop), and
#: what one whole frame decodes to depends on its bytes alone: the second listener on reuses it.
_LAST_WHOLE: list[tuple[Any, Any]] = [(None, None)]


class Decoder:
    """Bytes in, frames out. Sans-IO: no clock, no I/O, no logging; :meth:`feed` never raises.

    At most :data:`MAX_WIRE_RUN` bytes are held between calls (:attr:`buffered`); counters are
    in :attr:`stats`. One decoder per byte stream: it carries the partial frame between calls.
    """

    __slots__ = ("_discarding", "_partial", "stats")

    def __init__(self) -> None:
        self.stats = DecoderStats()
        self._partial = b""  # bytes after the last 0x00, a frame in progress
        self._discarding = False  # inside an overflowed run: drop up to the next 0x00

    @property
    def buffered(self) -> int:
        """Bytes held for the next call."""
        return len(self._partial)

    def feed(self, data: bytes | bytearray | memoryview) -> list[Frame]:
        """Decode ``data``, continuing the previous call's partial frame; return whole frames."""
        last = _LAST_WHOLE[0]
        if data is last[0] and not (self._partial or self._discarding):
            result = last[1]  # these very bytes, one whole frame, decoded for another listener
        else:
            if len(data) > _FEED_CHUNK:
                return self._feed_chunked(data)
            pieces = (data if type(data) is bytes else bytes(data)).split(b"\0")
            if not (len(pieces) == 3
                    and not (pieces[0] or pieces[2] or self._partial or self._discarding)):
                return self._feed_pieces(pieces)
            # The common case, one whole frame per call (0x00 piece 0x00, nothing carried over
            # or left): what _feed_pieces does for it, without the loop.
            piece = pieces[1]
            if not piece:
                return []
            result = decode_piece(piece)
            if type(data) is bytes:
                _LAST_WHOLE[0] = (data, result)
        if type(result) is Frame:
            if type(result.message) is Invalid:
                self.stats.invalid += 1
            else:
                self.stats.frames += 1
            return [result]
        self.stats.dropped[result] += 1
        return []

    def _feed_pieces(self, pieces: list[bytes]) -> list[Frame]:
        tail = pieces.pop()
        frames: list[Frame] = []
        if pieces:
            if self._discarding:
                self._discarding = False
                pieces[0] = b""  # the end of the overflowed run, counted already
            elif self._partial:
                pieces[0] = self._partial + pieces[0]
            stats = self.stats
            for piece in pieces:
                if not piece:
                    continue  # an empty frame is nothing
                result = decode_piece(piece)
                if isinstance(result, DropReason):
                    stats.dropped[result] += 1
                    continue
                frames.append(result)
                if type(result.message) is Invalid:
                    stats.invalid += 1
                else:
                    stats.frames += 1
        elif self._discarding:
            return frames
        else:
            tail = self._partial + tail
        if len(tail) > MAX_WIRE_RUN:
            self.stats.dropped[DropReason.OVERFLOW] += 1
            self._discarding = True
            tail = b""
        self._partial = tail
        return frames

    def _feed_chunked(self, data: bytes | bytearray | memoryview) -> list[Frame]:
        # bytes.split materialises every piece at once: 16 MiB of 0x00 is 16 Mi list slots
        # (8x the input). Cut a big input into chunks, as if it had arrived in several reads:
        # the decoder is built for arbitrary cuts, so the frames and counts are the same.
        frames: list[Frame] = []
        view = memoryview(data).cast("B")
        for i in range(0, len(view), _FEED_CHUNK):
            frames += self.feed(view[i : i + _FEED_CHUNK])
        return frames
