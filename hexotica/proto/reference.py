"""The reference codec: the same wire format, computed by construct and plain Python loops.

Theory of operation
-------------------
This module is slow on purpose and shares nothing with the fast path
(:mod:`hexotica.proto.framing`) except the construct schemas and the message classes: its
COBS is a transcription of Cheshire & Baker's loop, its CRC is the bitwise shift register, its
parsing and building is construct's (``RawCopy`` + ``Checksum`` for the CRC). Property tests
require both codecs to agree on every frame and on arbitrary bytes, and the codec benchmark
shows what the derived fast path buys over it.
"""

from __future__ import annotations

from typing import Any

import construct as cs

from hexotica.proto import schema as sc
from hexotica.proto.constants import (
    ALPHA_UNITS_PER_RAD,
    MAX_PAYLOAD,
    VERSION,
    DropReason,
    Instruction,
    NakReason,
)
from hexotica.proto.framing import Frame
from hexotica.proto.messages import (
    REQUESTS,
    Ack,
    ErrorRecord,
    Invalid,
    Message,
    Nak,
    SndStatus,
    broadcastable,
)


def crc16_bitwise(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16 with polynomial 0x1021, MSB first, no reflection, no final XOR, one bit at a time."""
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def cobs_encode(data: bytes) -> bytes:
    """COBS as in the paper: each block is a code byte (1 + its data length) and up to 254
    non-zero bytes; a zero ends a block, and a full block (code 0xFF) implies no zero."""
    out = bytearray()
    block = bytearray()
    full = False  # the last block was flushed because it was full, not because of a zero
    for byte in data:
        full = False
        if byte == 0:
            out += bytes([len(block) + 1]) + block
            block.clear()
        else:
            block.append(byte)
            if len(block) == 254:
                out += b"\xff" + block
                block.clear()
                full = True
    if not full:  # the final block; none after a full block that ends the data
        out += bytes([len(block) + 1]) + block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of :func:`cobs_encode`; ``ValueError`` on a zero byte or a code past the end."""
    out = bytearray()
    i = 0
    while i < len(data):
        code = data[i]
        block = data[i + 1 : i + code]
        if code == 0 or len(block) != code - 1 or 0 in block:
            raise ValueError("not COBS: a zero byte, or a code byte pointing past the end")
        out += block
        i += code
        if code != 0xFF and i < len(data):
            out.append(0)
    return bytes(out)


#: Longest encoded frame: raw frame of 4 + 40 + 2 bytes plus one code byte per 254.
MAX_ENCODED = (4 + MAX_PAYLOAD + 2) + (4 + MAX_PAYLOAD + 2 + 253) // 254


def _container(schema: Any, obj: Any) -> dict[str, Any]:
    # The schema's named fields read off the message object (Const fields build themselves).
    out: dict[str, Any] = {}
    for sub in schema.subcons:
        if not isinstance(sub, cs.Renamed) or isinstance(sub.subcon, cs.Const):
            continue
        value = getattr(obj, sub.name)
        out[sub.name] = (
            _container(sub.subcon, value) if isinstance(sub.subcon, cs.Struct) else value
        )
    return out


def _payload_schema(message: Message) -> Any:
    if isinstance(message, Ack):
        return sc.ACK
    if isinstance(message, Nak):
        return sc.NAK
    return sc.PAYLOADS[message.instruction]


def encode(frame: Frame) -> bytes:
    """The wire form of ``frame``, computed by construct."""
    payload = _payload_schema(frame.message).build(
        _container(_payload_schema(frame.message), frame.message)
    )
    ctl = {
        "version": VERSION,
        "reply": frame.reply,
        "broadcast": frame.broadcast,
        "nak": frame.nak,
        "reserved": 0,
    }
    header = {"ctl": ctl, "addr": frame.addr, "seq": frame.seq, "length": len(payload)}
    raw = sc.RAW_FRAME.build(
        {"body": {"value": {"header": header, "payload": payload}}, "crc": None}
    )
    return b"\0" + cobs_encode(raw) + b"\0"


def _message(cls: Any, parsed: Any) -> Message:
    kwargs: dict[str, Any] = {}
    for key, value in parsed.items():
        if (
            key.startswith("_")
            or key in ("reserved",)
            or (key == "instruction" and cls not in (Ack, Nak))
        ):
            continue
        if key == "alpha_units":
            kwargs["alpha"] = value / ALPHA_UNITS_PER_RAD
        elif key == "error":
            kwargs["error"] = ErrorRecord(
                **{k: v for k, v in value.items() if not k.startswith("_")}
            )
        else:
            kwargs[key] = value
    message: Message = cls(**kwargs)
    return message


def _decode_message(payload: bytes, reply: bool, broadcast: bool, nak: bool) -> Message:
    instruction = payload[0]
    known = instruction in {int(i) for i in Instruction}
    if nak:
        cls: Any = Nak
    elif reply:
        if not known:
            return Invalid(instruction, NakReason.UNKNOWN_INSTRUCTION)
        cls = SndStatus if instruction == Instruction.SND_STATUS else Ack
    elif instruction in REQUESTS:
        cls = REQUESTS[instruction]
    else:
        return Invalid(instruction, NakReason.UNKNOWN_INSTRUCTION)
    try:
        message = _message(cls, cls.SCHEMA.parse(payload))
    except cs.ConstructError:  # ValidationError, ConstError, TerminatedError, StreamError
        return Invalid(instruction, NakReason.BAD_VALUE)
    if broadcast and not broadcastable(message):
        return Invalid(instruction, NakReason.BAD_VALUE)
    return message


def decode_piece(piece: bytes) -> Frame | DropReason:
    """What :func:`hexotica.proto.framing.decode_piece` must answer for ``piece``."""
    if len(piece) > MAX_ENCODED:
        return DropReason.OVERFLOW
    try:
        raw = cobs_decode(piece)
    except ValueError:
        return DropReason.COBS
    try:
        header = sc.HEADER.parse(raw[:4])
    except cs.ConstructError:  # too short, or length outside 1..40
        return DropReason.LENGTH
    if len(raw) != 4 + header.length + 2:
        return DropReason.LENGTH
    try:
        sc.RAW_FRAME.parse(raw)
    except cs.ChecksumError:
        return DropReason.CRC
    ctl = header.ctl
    if ctl.version != VERSION:
        return DropReason.VERSION
    if ctl.reserved != 0:
        return DropReason.RESERVED
    if (ctl.reply and ctl.broadcast) or (ctl.nak and not ctl.reply):
        return DropReason.FLAGS
    if (header.addr == 0) != ctl.broadcast:
        return DropReason.ADDRESS
    message = _decode_message(raw[4:-2], ctl.reply, ctl.broadcast, ctl.nak)
    return Frame(header.addr, header.seq, message, ctl.reply, ctl.broadcast)
