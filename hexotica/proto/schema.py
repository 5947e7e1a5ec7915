"""The wire layout, written once: construct schemas for the header and every message.

Theory of operation
-------------------
PROTOCOL.md sections 1 and 2 are transcribed here as construct schemas and nowhere else. Field
order, width, signedness, byte order, constants and allowed ranges all live in these objects.
Two codecs are built from them:

* the reference codec (:mod:`hexotica.proto.reference`) runs construct itself, slowly (tens of
  microseconds per frame), and exists to be obviously right;
* the fast codec (:mod:`hexotica.proto.framing`) runs :class:`struct.Struct` formats that
  :func:`derive` computes from these schemas at import time, by walking their subcons. A format
  string is never written by hand.

Derivation rules (anything else is refused at import, so a schema that the fast path cannot
mirror exactly fails loudly instead of drifting):

* a big-endian ``FormatField`` (``Int8ub``, ``Int16sb``, ...) becomes its struct code;
* ``Const(value, field)`` becomes the field's code plus a check that the value is ``value``;
* :class:`Within` (our ``OneOf`` that remembers its valid values) adds a membership check;
* a nested ``Struct`` is flattened, its field names prefixed (``error.severity``);
* any other one-byte construct (the ``ctl`` BitStruct) becomes ``B``, and its meaning is
  tabulated by parsing all 256 byte values with construct;
* ``Terminated`` may only come last: the payload length must equal the derived size.

Every derived :class:`Layout` is checked against construct once at import (:func:`self_check`),
and property tests check both codecs agree on arbitrary values and bytes.
"""

from __future__ import annotations

import binascii
import struct
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import Any

import construct as cs

from hexotica.proto.constants import MAX_PAYLOAD, Instruction


class Within(cs.Validator):  # type: ignore[misc]
    """``OneOf`` that keeps its valid values, so the derived fast path can read them."""

    def __init__(self, subcon: Any, valids: Collection[int]) -> None:
        super().__init__(subcon)
        self.valids = valids

    def _validate(self, obj: Any, context: Any, path: Any) -> bool:
        return obj in self.valids


u8 = cs.Int8ub
flag = Within(u8, range(2))  # 0/1 exactly: construct's Flag would accept any non-zero byte
leg_one = Within(u8, range(0xFF))  # a single leg: 0xFF (every leg) is not allowed
leg_any = u8  # a single leg, or 0xFF for every leg the slave drives

#: ``ctl``: version (2 bits), RSP, BCAST, NAK, reserved (3 bits), most significant bit first.
CTL = cs.BitStruct(
    "version" / cs.BitsInteger(2),
    "reply" / cs.Flag,
    "broadcast" / cs.Flag,
    "nak" / cs.Flag,
    "reserved" / cs.BitsInteger(3),
)

#: The four bytes before the payload.
HEADER = cs.Struct(
    "ctl" / CTL,
    "addr" / u8,
    "seq" / u8,
    "length" / Within(u8, range(1, MAX_PAYLOAD + 1)),
)

#: CRC-16/CCITT-FALSE over header and payload, sent high byte first.
CRC = cs.Int16ub


def _crc16(data: bytes) -> int:
    return binascii.crc_hqx(data, 0xFFFF)


#: The whole unstuffed frame (what COBS carries), for the reference codec.
RAW_FRAME = cs.Struct(
    "body" / cs.RawCopy(cs.Struct("header" / HEADER, "payload" / cs.Bytes(cs.this.header.length))),
    "crc" / cs.Checksum(CRC, _crc16, cs.this.body.data),
    cs.Terminated,
)


def _message(instruction: Instruction, *fields: Any) -> Any:
    return cs.Struct("instruction" / cs.Const(int(instruction), u8), *fields, cs.Terminated)


#: The five bytes of ERROR.LIB's ``error_struct``.
ERROR_RECORD = cs.Struct(
    "num" / u8,
    "leg" / u8,
    "angle" / u8,
    "severity" / Within(u8, range(4)),
    "new" / flag,
)

MOVE_LEG = _message(
    Instruction.MOVE_LEG, "leg" / leg_one, "via" / Within(u8, range(4)), "speed" / u8
)
START_LEG = _message(
    Instruction.START_LEG, "leg" / leg_any, "speed" / u8, "reserved" / cs.Const(0, u8)
)
STOP_LEG = _message(Instruction.STOP_LEG, "leg" / leg_any)
REQ_STATUS = _message(Instruction.REQ_STATUS, "leg" / leg_one)
SND_STATUS = _message(
    Instruction.SND_STATUS,
    "leg" / leg_one,
    "via" / Within(u8, range(4)),
    "in_pos" / flag,
    "moving" / flag,
    "error" / ERROR_RECORD,
)
#: alpha in units of 1e-4 rad, |alpha| <= pi rounded.
DIRN = _message(
    Instruction.DIRN, "leg" / leg_any, "alpha_units" / Within(cs.Int16sb, range(-31416, 31417))
)
QUIT = _message(Instruction.QUIT)
#: MSG_ACK_CMD: the request's instruction echoed (only requests that are answered by ACK).
ACK = cs.Struct(
    "instruction"
    / Within(
        u8,
        frozenset(int(i) for i in Instruction) - {Instruction.REQ_STATUS, Instruction.SND_STATUS},
    ),
    cs.Terminated,
)
#: NAK (ctl NAK bit set): the request's instruction, whatever it was, and the reason.
NAK = cs.Struct("instruction" / u8, "reason" / Within(u8, range(1, 5)), cs.Terminated)


@dataclass(frozen=True, slots=True)
class Field:
    """One byte-aligned field of a derived layout."""

    name: str  #: dotted path from the schema (``error.severity``)
    code: str  #: struct code (``B``, ``h``)
    valids: Collection[int]  #: allowed wire values
    const: int | None = None  #: the value a ``Const`` field must hold
    table: Any = None  #: the one-byte construct whose values are tabulated (``ctl``)

    @property
    def narrower(self) -> bool:
        """Whether fewer values are allowed than the struct code can hold (decoding checks it)."""
        wire = _CODE_RANGES[self.code]
        if isinstance(self.valids, range) and self.valids.step == 1:
            return self.valids.start > wire.start or self.valids.stop < wire.stop
        return not frozenset(wire) <= frozenset(self.valids)

    @property
    def allowed(self) -> Collection[int]:
        """``valids`` as the fastest container to test: a frozenset when small."""
        if isinstance(self.valids, range) and len(self.valids) > 256:
            return self.valids
        return frozenset(self.valids)


@dataclass(frozen=True, slots=True)
class Layout:
    """A schema flattened into one :class:`struct.Struct`, with the checks construct would make."""

    fields: tuple[Field, ...]
    struct: struct.Struct

    @property
    def size(self) -> int:
        return self.struct.size

    @property
    def format(self) -> str:
        return self.struct.format

    def index(self, name: str) -> int:
        """Position of the field called ``name`` in the unpacked tuple."""
        return [f.name for f in self.fields].index(name)

    def first_invalid(self, values: Sequence[Any]) -> int | None:
        """Index of the first value that construct would refuse, or None."""
        for i, (value, f) in enumerate(zip(values, self.fields, strict=True)):
            if not isinstance(value, int) or value not in f.valids:
                return i
        return None


_CODE_RANGES = {
    c: range(lo, hi)
    for c, lo, hi in [
        ("B", 0, 1 << 8),
        ("b", -(1 << 7), 1 << 7),
        ("H", 0, 1 << 16),
        ("h", -(1 << 15), 1 << 15),
    ]
}


def code_range(code: str) -> range:
    """The values a struct code can hold (``B``: 0..255)."""
    return _CODE_RANGES[code]


def _fields(con: Any, prefix: str) -> list[Field]:
    if isinstance(con, cs.Renamed):
        return _fields(con.subcon, prefix + con.name)
    if isinstance(con, cs.Struct):
        out: list[Field] = []
        for i, sub in enumerate(con.subcons):
            if sub is cs.Terminated:
                if i != len(con.subcons) - 1:
                    raise TypeError("Terminated must be the last field of a schema")
                continue
            if not isinstance(sub, cs.Renamed) or not sub.name:
                raise TypeError(f"unnamed field {sub!r} cannot be derived")
            out += _fields(sub, f"{prefix}." if prefix else "")
        return out
    if isinstance(con, cs.Const):
        (f,) = _fields(con.subcon, prefix)
        return [Field(prefix, f.code, range(con.value, con.value + 1), con.value)]
    if isinstance(con, Within):
        (f,) = _fields(con.subcon, prefix)
        return [Field(prefix, f.code, con.valids)]
    if isinstance(con, cs.FormatField):
        order, code = con.fmtstr[0], con.fmtstr[1:]
        if order != ">" or code not in _CODE_RANGES:
            raise TypeError(f"{prefix}: only big-endian integers are derivable, got {con.fmtstr}")
        return [Field(prefix, code, _CODE_RANGES[code])]
    if con.sizeof() == 1:  # tabulated by the caller (the ctl BitStruct)
        return [Field(prefix, "B", _CODE_RANGES["B"], table=con)]
    raise TypeError(f"{prefix}: {con!r} has no struct equivalent")


def derive(schema: Any) -> Layout:
    """Flatten a construct ``Struct`` into a :class:`Layout` (see the module's rules)."""
    fields = tuple(_fields(schema, ""))
    return Layout(fields, struct.Struct(">" + "".join(f.code for f in fields)))


def _sample(layout: Layout, pick: int) -> tuple[int, ...]:
    return tuple(sorted(f.valids)[pick] for f in layout.fields)


def _nest(layout: Layout, values: Sequence[int]) -> dict[str, Any]:
    tree: dict[str, Any] = {}
    for f, v in zip(layout.fields, values, strict=True):
        *parents, leaf = f.name.split(".")
        node = tree
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = f.table.parse(bytes([v])) if f.table is not None else v
    return tree


def flatten(layout: Layout, parsed: Any) -> tuple[Any, ...]:
    """The values of a construct parse result, in the layout's order (tabulated ones rebuilt)."""
    out = []
    for f in layout.fields:
        node = parsed
        for part in f.name.split("."):
            node = node[part]
        out.append(f.table.build(node)[0] if f.table is not None else node)
    return tuple(out)


def self_check(schema: Any, layout: Layout) -> None:
    """Assert that construct and the derived struct agree at both ends of every field's range."""
    for pick in (0, -1):
        values = _sample(layout, pick)
        wire = layout.struct.pack(*values)
        if (
            schema.build(_nest(layout, values)) != wire
            or flatten(layout, schema.parse(wire)) != values
        ):
            raise AssertionError(f"construct and {layout.format} disagree on {values}")


#: Every payload schema by instruction, as it appears in a request or an ordinary reply.
PAYLOADS: dict[int, Any] = {
    Instruction.MOVE_LEG: MOVE_LEG,
    Instruction.START_LEG: START_LEG,
    Instruction.STOP_LEG: STOP_LEG,
    Instruction.REQ_STATUS: REQ_STATUS,
    Instruction.SND_STATUS: SND_STATUS,
    Instruction.DIRN: DIRN,
    Instruction.QUIT: QUIT,
}
HEADER_LAYOUT = derive(HEADER)
CRC_STRUCT = struct.Struct(CRC.fmtstr)
self_check(HEADER, HEADER_LAYOUT)
