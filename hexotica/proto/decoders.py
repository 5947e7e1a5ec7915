"""Frame decoders generated from the derived layouts: one function per kind of frame and message.

Theory of operation
-------------------
Once a piece has passed COBS, the length byte and the CRC (:func:`~hexotica.proto.decode_piece`),
everything else about it is decided by two bytes: ``ctl`` (which kind of frame: a request, a
broadcast, a reply, a NAK, or a drop reason) and the instruction. :func:`table` builds, at
import, a 256 x 256 table indexed by those two bytes, whose entries are functions generated
from the message classes' derived layouts (:mod:`hexotica.proto.schema`), so that judging the
rest of the frame is one indexed call, with nothing looked up or looped over at run time.

A generated function, for one kind of frame and one message class:

* checks the address (addr 0 exactly when broadcast) and the payload length (the layout's size);
* unpacks the payload with the layout's ``struct`` (the wire tuple the message keeps);
* range-checks only the fields whose allowed values are narrower than their wire code's (leg
  0..254 in a ``B``, via 0..3, alpha within int16): what the wire guarantees is not checked
  again, and the instruction byte is known from the table's index;
* stores the fields in a draft of the class (:func:`~hexotica.proto.messages.draft`) and then
  the frame in a draft of ``Frame``: plain slot stores instead of one ``object.__setattr__`` per
  field, and no constructor, whose checks these values already passed;
* for a class with at most :data:`INTERN_LIMIT` valid payloads, looks the payload bytes up
  first: such a class's messages are interned, each decoded, checked and kept the first time
  its bytes arrive (the cache can hold every valid payload, so it needs no eviction).

A refused value gives ``Frame(message=Invalid(instruction, BAD_VALUE))`` exactly as the generic
path would; the recognition rules (which class an instruction means in which kind of frame)
are :func:`recognise`, written once. :func:`self_check` runs every (ctl kind, instruction)
entry at import on values at both ends of every range, one past each checked range, a wrong
length and both kinds of address, against the validating constructors, comparing the exact
types stored; the property tests compare the whole path with the construct
reference codec on arbitrary CRC-valid pieces.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, cast

from hexotica.proto import schema as sc
from hexotica.proto.constants import DropReason, Instruction, NakReason
from hexotica.proto.messages import (
    REQUESTS,
    Ack,
    Invalid,
    Nak,
    SndStatus,
    WireStruct,
    broadcastable,
    draft,
    field_source,
    shape,
)

#: ``(reply, broadcast, nak)`` as tabulated from the ctl BitStruct, or why the ctl is refused
CtlMeaning = DropReason | tuple[bool, bool, bool]
#: judges a raw frame whose length and CRC are right: the frame, or why it was dropped
Judge = Callable[[bytes], Any]
#: A class with at most this many valid payloads is interned (REQ_STATUS, STOP_LEG, QUIT, ACK,
#: NAK): its cache can hold every message it will ever see, so it is bounded without eviction.
INTERN_LIMIT = 1024

_INSTRUCTIONS = frozenset(int(i) for i in Instruction)
_SND = int(Instruction.SND_STATUS)


def recognise(reply: bool, nak: bool, instruction: int) -> type[WireStruct] | None:
    """The message class ``payload[0]`` means in this kind of frame; None: unknown instruction.

    A NAK is a Nak whatever its instruction; a reply is SndStatus for SND_STATUS and otherwise
    an Ack (whose schema refuses REQ_STATUS); a request is the instruction's class.
    """
    if nak:
        return Nak
    if reply:
        if instruction not in _INSTRUCTIONS:
            return None
        return SndStatus if instruction == _SND else Ack
    return REQUESTS.get(instruction)


def _offsets(layout: sc.Layout) -> dict[str, int]:
    # Byte offset of each field: the struct size of the codes before it.
    return {
        f.name: struct.calcsize(">" + "".join(g.code for g in layout.fields[:i]))
        for i, f in enumerate(layout.fields)
    }


class _Generator:
    """Writes and compiles the table's functions for one ``Frame`` class and header layout."""

    def __init__(self, frame_cls: type[Any], header: sc.Layout, overhead: int) -> None:
        offsets = _offsets(header)
        if any(f.code != "B" for f in header.fields):  # framing indexes header bytes by field
            raise TypeError(f"header fields must be one byte each, got {header.format}")
        self.addr, self.seq = offsets["addr"], offsets["seq"]
        self.header_size = header.size
        self.overhead = overhead
        self.frame_cls = frame_cls
        self.frame_draft = draft(frame_cls)
        self.frame_fields = tuple(f.name for f in fields(frame_cls))
        if set(self.frame_fields) != set(frame_cls.__slots__):
            raise TypeError(f"{frame_cls.__name__}: every slot must be a dataclass field")
        self.sources: dict[str, str] = {}
        #: the interned messages of each class that is interned, by payload bytes
        self.interned: dict[type[WireStruct], dict[bytes, Any]] = {}
        self._made: dict[tuple[Any, ...], Judge] = {}

    def _frame_lines(self, message: str, reply: bool, broadcast: bool) -> list[str]:
        values = {
            "addr": "addr",
            "seq": f"raw[{self.seq}]",
            "message": message,
            "reply": repr(reply),
            "broadcast": repr(broadcast),
        }
        return [
            "f = FrameDraft()",
            *(f"f.{name} = {values[name]}" for name in self.frame_fields),
            "f.__class__ = Frame",
            "return f",
        ]

    def _compile(self, name: str, lines: list[str], namespace: dict[str, Any]) -> Judge:
        source = f"def {name}(raw):\n" + "".join(f"    {line}\n" for line in lines)
        namespace |= {
            "FrameDraft": self.frame_draft,
            "Frame": self.frame_cls,
            "Invalid": Invalid,
            "ADDRESS": DropReason.ADDRESS,
        }
        # A file name inside this package, so that tools which attribute work to hexotica/proto
        # (the decoder's linear-work test) see the generated code too.
        exec(compile(source, f"{__file__}<{name}>", "exec"), namespace)
        self.sources[name] = source
        judge: Judge = namespace[name]
        return judge

    def _address_check(self, broadcast: bool) -> list[str]:
        return [
            f"addr = raw[{self.addr}]",
            f"if {'addr' if broadcast else 'not addr'}:",
            "    return ADDRESS",
        ]

    def invalid(self, reply: bool, broadcast: bool, reason: NakReason) -> Judge:
        """Every frame of this kind is ``Invalid(payload[0], reason)`` (after the address)."""
        key = ("invalid", reply, broadcast, reason)
        if key not in self._made:
            kind = _kind(reply, broadcast, False)
            lines = [
                *self._address_check(broadcast),
                *self._frame_lines(f"Invalid(raw[{self.header_size}], REASON)", reply, broadcast),
            ]
            self._made[key] = self._compile(
                f"invalid_{kind}_{reason.name.lower()}", lines, {"REASON": reason}
            )
        return self._made[key]

    def message(
        self, cls: type[WireStruct], reply: bool, broadcast: bool, nak: bool, instruction: int
    ) -> Judge:
        """Frames of this kind whose instruction byte is ``instruction``, carrying a ``cls``."""
        layout = cls.LAYOUT
        first = layout.fields[0]
        if first.name != "instruction":
            raise TypeError(f"{cls.__name__}: a payload starts with its instruction")
        if instruction not in first.valids:  # e.g. an ACK of REQ_STATUS
            return self.invalid(reply, broadcast, NakReason.BAD_VALUE)
        key = ("message", cls, reply, broadcast, nak)
        if key in self._made:
            return self._made[key]
        names = [f"v{i}" for i in range(len(layout.fields))]
        checks = [f"{names[i]} in c{i}" for i, f in enumerate(layout.fields) if i and f.narrower]
        namespace: dict[str, Any] = {
            f"c{i}": f.allowed for i, f in enumerate(layout.fields) if i and f.narrower
        }
        namespace |= {
            "unpack": layout.struct.unpack_from,
            "Draft": cls._draft,
            "Cls": cls,
            "args": cls._args,
            "broadcastable": broadcastable,
        }
        if cls._default_args:  # inlined: the wire values are already in local variables
            wire = {f.name: names[i] for i, f in enumerate(layout.fields)}
            statements, exprs, used = field_source(cls, wire)
            namespace |= used
            stores = [
                *statements,
                *(f"m.{n} = {e}" for n, e in zip(cls._names, exprs, strict=True)),
            ]
        elif cls._names:
            stores = [f"{', '.join(f'm.{n}' for n in cls._names)}, = args(w)"]
        else:
            stores = []
        # A refused message: the kind's BAD_VALUE judge (its address check has passed already).
        namespace["bad"] = self.invalid(reply, broadcast, NakReason.BAD_VALUE)
        decode = [f"w = unpack(raw, {self.header_size})", f"{', '.join(names)}, = w"]
        if checks:
            decode += [f"if not ({' and '.join(checks)}):", "    return bad(raw)"]
        decode += ["m = Draft()", *stores, "m._wire = w", "m.__class__ = Cls"]
        lines = [
            *self._address_check(broadcast),
            f"if len(raw) != {layout.size + self.overhead}:",
            "    return bad(raw)",
        ]
        if math.prod(len(f.valids) for f in layout.fields) <= INTERN_LIMIT:
            # Every valid payload of this class fits the cache: keep each message the first
            # time it is decoded, and hand out that (immutable) object when the bytes recur.
            namespace["cache"] = self.interned.setdefault(cls, {})
            lines += [
                f"key = raw[{self.header_size}:{self.header_size + layout.size}]",
                "m = cache.get(key)",
                "if m is None:",
                *_indent(decode),
                "    cache[key] = m",
            ]
        else:
            lines += decode
        if broadcast:
            lines += ["if not broadcastable(m):", "    return bad(raw)"]
        lines += self._frame_lines("m", reply, broadcast)
        judge = self._compile(f"{_kind(reply, broadcast, nak)}_{cls.__name__}", lines, namespace)
        self._made[key] = judge
        return judge

    @property
    def judges(self) -> list[Judge]:
        """Every distinct function generated so far."""
        return list(self._made.values())


def _indent(lines: list[str]) -> list[str]:
    return [f"    {line}" for line in lines]


def _kind(reply: bool, broadcast: bool, nak: bool) -> str:
    if nak:
        return "nak"
    return "reply" if reply else "broadcast" if broadcast else "request"


def _refuse(reason: DropReason) -> Judge:
    def refuse(raw: bytes) -> DropReason:
        return reason

    return refuse


@dataclass(frozen=True)
class Table:
    """What :func:`table` generated."""

    judge: list[list[Judge]]  #: indexed ``[ctl][instruction]``
    judges: list[Judge]  #: every distinct generated function
    sources: dict[str, str]  #: their source text, by function name
    interned: dict[
        type[WireStruct], dict[bytes, Any]
    ]  #: the interned messages, by class and payload


def table(
    frame_cls: type[Any], header: sc.Layout, overhead: int, meaning: list[CtlMeaning]
) -> Table:
    """The generated judges for every ``ctl`` byte and instruction byte."""
    gen = _Generator(frame_cls, header, overhead)
    rows: dict[CtlMeaning, list[Judge]] = {}
    for m in meaning:
        if m in rows:
            continue
        if isinstance(m, DropReason):
            rows[m] = [_refuse(m)] * 256
            continue
        reply, broadcast, nak = m
        row = []
        for instruction in range(256):
            cls = recognise(reply, nak, instruction)
            if cls is None:
                row.append(gen.invalid(reply, broadcast, NakReason.UNKNOWN_INSTRUCTION))
            else:
                row.append(gen.message(cls, reply, broadcast, nak, instruction))
        rows[m] = row
    return Table([rows[m] for m in meaning], gen.judges, gen.sources, gen.interned)


def _expected(
    frame_cls: type[Any],
    m: tuple[bool, bool, bool],
    addr: int,
    seq: int,
    payload: tuple[int, ...],
    size_ok: bool,
) -> Any:
    # The generic path, step by step, with the validating constructors: what a judge must give.
    reply, broadcast, nak = m
    if (addr == 0) != broadcast:
        return DropReason.ADDRESS
    instruction = payload[0]
    cls = recognise(reply, nak, instruction)
    message: Any
    if cls is None:
        message = Invalid(instruction, NakReason.UNKNOWN_INSTRUCTION)
    elif not size_ok or cls.LAYOUT.first_invalid(payload) is not None:
        message = Invalid(instruction, NakReason.BAD_VALUE)
    else:
        decoded = cls._decode(payload)
        init = {f.name: getattr(decoded, f.name) for f in fields(cast(Any, cls)) if f.init}
        message = cls(**init)
        if broadcast and not broadcastable(message):
            message = Invalid(instruction, NakReason.BAD_VALUE)
    return frame_cls(addr, seq, message, reply=reply, broadcast=broadcast)


def _samples(layout: sc.Layout, instruction: int) -> list[tuple[int, ...]]:
    # Both ends of every range, then each checked field one past its range where the code allows.
    out = [(instruction, *sc._sample(layout, pick)[1:]) for pick in (0, -1)]
    for i, f in enumerate(layout.fields):
        if i and f.narrower:
            wire, top = sc.code_range(f.code), max(f.valids)
            past = top + 1 if top + 1 in wire else min(f.valids) - 1
            out.append(tuple(past if j == i else v for j, v in enumerate(out[0])))
    return out


def self_check(
    frame_cls: type[Any],
    header: sc.Layout,
    overhead: int,
    meaning: list[CtlMeaning],
    judges: list[list[Judge]],
) -> None:
    """Run every (ctl kind, instruction) entry of the table on sample frames against the generic
    path built with the validating constructors; raise AssertionError on any difference."""
    seen: set[CtlMeaning] = set()
    for ctl, m in enumerate(meaning):
        if isinstance(m, DropReason) or m in seen:
            continue
        seen.add(m)
        for instruction in range(256):
            cls = recognise(m[0], m[2], instruction)
            layout = cls.LAYOUT if cls is not None else sc.derive(sc.QUIT)
            samples = _samples(layout, instruction)
            if cls is None and instruction not in (0, 255):
                samples = samples[:1]  # one judge serves every unknown instruction
            for values in samples:
                payload = layout.struct.pack(*values)
                for addr in (0, 1):
                    for extra in (b"", b"\x00"):
                        raw = bytes([ctl, addr, 7, len(payload + extra)]) + payload + extra
                        got = judges[ctl][instruction](raw + bytes(2))
                        want = _expected(frame_cls, m, addr, 7, values, not extra)
                        if got != want or (
                            isinstance(want, frame_cls)
                            and shape(got.message) != shape(want.message)
                        ):
                            raise AssertionError(
                                f"generated decoder for ctl {ctl:#04x} instruction"
                                f" {instruction:#04x} gave {got!r} for {raw.hex()}, not {want!r}"
                            )
