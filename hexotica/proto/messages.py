"""Typed, immutable messages: one class per row of PROTOCOL.md section 2.

Theory of operation
-------------------
Each class is bound to its construct schema (:mod:`hexotica.proto.schema`). Its attribute names
are the schema's field names, so the tuple of wire values is read straight off the instance with
one ``attrgetter`` built from the schema, constants included (``instruction`` and ``reserved``
are class attributes). Construction validates that tuple against the ranges the schema declares
and keeps it: a message that exists is a message that can be sent, and encoding it is a single
``struct.pack``.

The decoder builds messages without the constructor: the same range checks on the unpacked
tuple, then the fields stored directly (the constructor's type checks are moot for values that
came out of ``struct``). Each class maps wire values to its fields in ``_args``; by default a
field takes the wire value of the schema field with its name, and a class overrides ``_args``
only where it converts (flags to bools, bytes to enums, units to radians). Storing the fields
goes through a *draft*: a plain class with the same slots, whose attributes are set at the cost
of an ordinary store, and whose instance then becomes the frozen class by ``__class__``
assignment (CPython allows it between classes of identical layout; :func:`draft` makes one and
checks that it is). An import-time check proves, for every class, that this path and the
validating constructor build equal objects; a refused tuple becomes :class:`Invalid`.

``Dirn.alpha`` is radians in the API and an int16 of 1e-4 rad on the wire. The constructor
rounds ``alpha * 10000`` to the nearest integer, ties to even (Python's ``round``), and stores
``alpha`` back as ``units / 10000``: the message holds exactly what goes on the wire, so
``decode(encode(m)) == m`` for every message.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass, field, fields
from itertools import repeat
from operator import attrgetter, contains
from typing import Any, ClassVar, TypeAlias, cast

from hexotica.proto import schema as sc
from hexotica.proto.constants import (
    ALL_LEGS,
    ALPHA_UNITS_PER_RAD,
    Instruction,
    NakReason,
    Severity,
)
from hexotica.proto.errors import LocalProtocolError


def _describe(valids: Collection[int]) -> str:
    if isinstance(valids, range):
        return f"{valids[0]}" if len(valids) == 1 else f"in {valids[0]}..{valids[-1]}"
    return "one of " + ", ".join(str(v) for v in sorted(valids))


# Enum members by value: indexing a dict is several times cheaper than calling the enum.
_SEVERITY = {int(m): m for m in Severity}
_INSTRUCTION = {int(m): m for m in Instruction}
_REASON = {int(m): m for m in NakReason}


class WireStruct:
    """Behaviour shared by every schema-bound class (messages and the error record)."""

    __slots__ = ()
    SCHEMA: ClassVar[Any]
    LAYOUT: ClassVar[sc.Layout]
    _read: ClassVar[Callable[..., tuple[Any, ...]]]
    _valids: ClassVar[tuple[Collection[int], ...]]
    _names: ClassVar[tuple[str, ...]]  # the dataclass fields that _args fills, in order
    _build: ClassVar[Callable[[tuple[Any, ...], tuple[int, ...]], Any]]
    _numbers: ClassVar[tuple[int, ...]]  # indices of the wire values that are numbers, not flags
    _default_args: ClassVar[bool]  # _args is the default mapping (field_source), not an override
    _draft: ClassVar[type]  # the mutable twin that decoded instances are built in
    _wire: tuple[int, ...]

    def _validate(self) -> None:
        try:
            values = self._read(self)
        except AttributeError as exc:  # e.g. SndStatus(error=None)
            raise LocalProtocolError(f"{type(self).__name__}: {exc}") from None
        # Two C-level passes for the common case; the slow loop only finds what to complain about.
        if not (
            all(map(isinstance, values, repeat(int))) and all(map(contains, self._valids, values))
        ):
            i = self.LAYOUT.first_invalid(values)
            assert i is not None
            raise LocalProtocolError(self._complaint(self.LAYOUT.fields[i], values[i]))
        # A bool is an int to isinstance, and True is in range(256): refuse it where a number is
        # meant (MoveLeg(True, 0, 0) is a bug in the caller, not leg 1). Flags may be bools.
        for i in self._numbers:
            if type(values[i]) is bool:
                f = self.LAYOUT.fields[i]
                raise LocalProtocolError(
                    f"{type(self).__name__}.{f.name} must be an integer, not a bool,"
                    f" got {values[i]!r}"
                )
        object.__setattr__(self, "_wire", values)

    def _complaint(self, f: sc.Field, value: object) -> str:
        return f"{type(self).__name__}.{f.name} must be {_describe(f.valids)}, got {value!r}"

    @classmethod
    def _args(cls, v: tuple[int, ...]) -> tuple[Any, ...]:
        """The values of ``_names`` for unpacked wire values ``v`` (already range-checked).

        A class that does not define it gets the default mapping, generated by :func:`_bind`
        from :func:`field_source`; the generated frame decoders inline that default and call an
        override.
        """
        raise NotImplementedError

    @classmethod
    def _decode(cls, v: tuple[int, ...]) -> Any:
        """The message for unpacked wire values, or None if construct would refuse them.

        The decoder's path: the same range checks as the constructor (on values that
        ``struct`` guarantees are ints), then the fields set directly. ``_check_inverse``
        proves at import that it builds what the constructor builds.
        """
        if not all(map(contains, cls._valids, v)):
            return None
        return cls._build(cls._args(v), v)


def draft(cls: type[Any]) -> type:
    """A mutable twin of the slotted class ``cls``: same base, same slots, no frozen checks.

    An instance built in it and then given ``__class__ = cls`` *is* a ``cls`` (equal, same hash,
    frozen from then on). Refused here, at import, if CPython would refuse the assignment.
    """
    slots = cls.__dict__.get("__slots__")
    if slots is None:
        raise TypeError(f"{cls.__name__} has no __slots__ of its own: no draft can mirror it")
    twin = type(f"{cls.__name__}Draft", (cls.__base__ or object,), {"__slots__": slots})
    probe: Any = twin()
    try:
        probe.__class__ = cls
    except TypeError as exc:
        raise TypeError(f"{cls.__name__} cannot be built in a draft: {exc}") from None
    return twin


def _builder(cls: type[Any]) -> Callable[[tuple[Any, ...], tuple[int, ...]], Any]:
    # What the __init__ generated by dataclasses stores, minus __post_init__, at the cost of
    # plain slot stores: the fields set on a draft instance, which then becomes a cls.
    body = "".join(f"    o.{name} = a[{i}]\n" for i, name in enumerate(cls._names))
    source = (
        f"def build(a, w):\n    o = Draft()\n{body}    o._wire = w\n"
        "    o.__class__ = cls\n    return o\n"
    )
    namespace = {"Draft": cls._draft, "cls": cls}
    exec(source, namespace)
    return cast(Callable[[tuple[Any, ...], tuple[int, ...]], Any], namespace["build"])


#: what the default mapping does to a wire value for a field of this annotation
_CONVERSIONS = {"int": "{}", "bool": "{} == 1"} | {
    name: f"_{name.upper()}[{{}}]" for name in ("Severity", "Instruction", "NakReason")
}


def field_source(
    cls: type[WireStruct], wire: dict[str, str], prefix: str = ""
) -> tuple[list[str], list[str], dict[str, Any]]:
    """Python source of the default mapping from wire values to ``cls``'s fields.

    ``wire`` names the variable holding each (dotted) schema field's value. A field is the
    same-named wire value, converted by its annotation: ``int`` as is, ``bool`` as ``== 1`` (the
    range check allowed only 0 and 1), an enum as its member; a field annotated with a bound
    class (``error: ErrorRecord``) is that record, built in its draft from the ``error.*``
    values. Returns the statements to run first, one expression per ``_names`` field, and the
    globals they use. Used for ``_args`` and inlined by the generated frame decoders.
    """
    statements: list[str] = []
    exprs: list[str] = []
    names: dict[str, Any] = {
        "_SEVERITY": _SEVERITY,
        "_INSTRUCTION": _INSTRUCTION,
        "_NAKREASON": _REASON,
    }
    for n in cls._names:
        annotation = cls.__annotations__.get(n)
        nested = globals().get(annotation) if isinstance(annotation, str) else None
        dotted = prefix + n
        if isinstance(nested, type) and issubclass(nested, WireStruct):
            inner, values, used = field_source(nested, wire, dotted + ".")
            var = "_" + dotted.replace(".", "_")
            parts = ", ".join(wire[f"{dotted}.{f.name}"] for f in nested.LAYOUT.fields)
            statements += [
                *inner,
                f"{var} = {nested.__name__}Draft()",
                *(f"{var}.{f} = {x}" for f, x in zip(nested._names, values, strict=True)),
                f"{var}._wire = ({parts},)",
                f"{var}.__class__ = {nested.__name__}",
            ]
            names |= used | {f"{nested.__name__}Draft": nested._draft, nested.__name__: nested}
            exprs.append(var)
        elif dotted in wire and annotation in _CONVERSIONS:
            exprs.append(_CONVERSIONS[annotation].format(wire[dotted]))
        else:
            raise TypeError(
                f"{cls.__name__}.{n} ({annotation}) has no default mapping from the wire:"
                " define _args"
            )
    return statements, exprs, names


def _default_args(cls: type[WireStruct]) -> Callable[[tuple[int, ...]], tuple[Any, ...]]:
    wire = {f.name: f"v[{i}]" for i, f in enumerate(cls.LAYOUT.fields)}
    statements, exprs, names = field_source(cls, wire)
    body = "".join(f"    {line}\n" for line in statements)
    source = f"def args(v):\n{body}    return ({''.join(e + ', ' for e in exprs)})\n"
    exec(source, names)
    return cast(Callable[[tuple[int, ...]], tuple[Any, ...]], names["args"])


def _bind(schema: Any) -> Callable[[type[Any]], type[Any]]:
    """Bind a dataclass to its schema: derive the layout and the reader of its wire values."""

    def bind(cls: type[Any]) -> type[Any]:
        layout = sc.derive(schema)
        sc.self_check(schema, layout)
        names = [f.name for f in layout.fields]
        getter = attrgetter(*names)
        cls.SCHEMA, cls.LAYOUT = schema, layout
        cls._valids = tuple(f.allowed for f in layout.fields)
        cls._read = staticmethod(getter if len(names) > 1 else lambda o: (getter(o),))
        cls._names = tuple(f.name for f in fields(cls) if f.name != "_wire")
        cls._draft = draft(cls)
        cls._default_args = "_args" not in cls.__dict__
        if cls._default_args:
            cls._args = staticmethod(_default_args(cls))
        cls._build = staticmethod(_builder(cls))
        cls._numbers = tuple(i for i, n in enumerate(names) if not _is_flag(cls, n))
        return cls

    return bind


def _is_flag(cls: type[Any], name: str) -> bool:
    """Whether schema field ``name`` (``"error.new"`` for a nested one) is a bool attribute."""
    head, _, rest = name.partition(".")
    annotation = cls.__annotations__.get(head)
    if rest:
        return _is_flag(globals()[annotation], rest) if isinstance(annotation, str) else False
    return annotation == "bool"


def shape(value: Any) -> tuple[Any, ...]:
    """The exact class of ``value`` and the types of everything it stores, nested records
    included: equality alone would let ``1`` pass for ``True`` or an int for an enum member."""
    return (
        type(value),
        *(
            shape(v) if isinstance(v, WireStruct) else type(v)
            for v in (getattr(value, s) for s in type(value).__slots__)
        ),
    )


def _check_inverse(cls: type[WireStruct]) -> None:
    # _args is the one place a class maps wire values back to its fields: check, at both ends of
    # every range, that the decoder's path builds what the validating constructor builds.
    for pick in (0, -1):
        values = sc._sample(cls.LAYOUT, pick)
        decoded = cls._decode(values)
        init = {f.name: getattr(decoded, f.name) for f in fields(cast(Any, cls)) if f.init}
        rebuilt = cls(**init)
        if (
            decoded != rebuilt
            or shape(decoded) != shape(rebuilt)
            or decoded._wire != values
            or rebuilt._wire != values
        ):
            raise AssertionError(f"{cls.__name__}._args is not the inverse of its schema")


@_bind(sc.ERROR_RECORD)
@dataclass(frozen=True, slots=True)
class ErrorRecord(WireStruct):
    """ERROR.LIB's ``error_struct``: five bytes of SND_STATUS. ``NONE`` (all zero) is no error.

    ``angle`` is the joint index (0 coxa, 1 femur, 2 tibia) at which the error occurred; ``num``
    is an :class:`~hexotica.proto.ErrorCode` value, kept as an int so that a newer slave's codes
    still decode.
    """

    num: int
    leg: int
    angle: int
    severity: Severity
    new: bool
    _wire: tuple[int, ...] = field(init=False, repr=False, compare=False)
    NONE: ClassVar[ErrorRecord]

    def __post_init__(self) -> None:
        self._validate()
        object.__setattr__(self, "num", int(self.num))  # an ErrorCode is stored as its int
        object.__setattr__(self, "severity", _SEVERITY[self.severity])
        object.__setattr__(self, "new", bool(self.new))


ErrorRecord.NONE = ErrorRecord(0, 0, 0, Severity.NONE, False)


@_bind(sc.MOVE_LEG)
@dataclass(frozen=True, slots=True)
class MoveLeg(WireStruct):
    """MSG_MOVE_LEG: move ``leg`` (0..254) to via point ``via`` (0..3) at ``speed`` mm/s."""

    leg: int
    via: int
    speed: int
    _wire: tuple[int, ...] = field(init=False, repr=False, compare=False)
    instruction: ClassVar[Instruction] = Instruction.MOVE_LEG

    def __post_init__(self) -> None:
        self._validate()


def _highest(cls: type[WireStruct], name: str) -> int:
    return max(cls.LAYOUT.fields[cls.LAYOUT.index(name)].valids)


#: the fastest foot speed a MOVE_LEG can ask for, mm/s: the largest value its schema's
#: ``speed`` field holds (one byte). The one home of "255 mm/s".
MAX_SPEED = _highest(MoveLeg, "speed")


@_bind(sc.START_LEG)
@dataclass(frozen=True, slots=True)
class StartLeg(WireStruct):
    """MSG_START_LEG: start stepping ``leg`` (or ALL_LEGS) through its via points at ``speed``."""

    leg: int
    speed: int
    _wire: tuple[int, ...] = field(init=False, repr=False, compare=False)
    instruction: ClassVar[Instruction] = Instruction.START_LEG
    reserved: ClassVar[int] = 0

    def __post_init__(self) -> None:
        self._validate()


@_bind(sc.STOP_LEG)
@dataclass(frozen=True, slots=True)
class StopLeg(WireStruct):
    """MSG_STOP_LEG: stop ``leg`` (or ALL_LEGS)."""

    leg: int
    _wire: tuple[int, ...] = field(init=False, repr=False, compare=False)
    instruction: ClassVar[Instruction] = Instruction.STOP_LEG

    def __post_init__(self) -> None:
        self._validate()


@_bind(sc.REQ_STATUS)
@dataclass(frozen=True, slots=True)
class ReqStatus(WireStruct):
    """MSG_REQ_STATUS: ask for ``leg``'s status (0..254); answered by SND_STATUS."""

    leg: int
    _wire: tuple[int, ...] = field(init=False, repr=False, compare=False)
    instruction: ClassVar[Instruction] = Instruction.REQ_STATUS

    def __post_init__(self) -> None:
        self._validate()


@_bind(sc.SND_STATUS)
@dataclass(frozen=True, slots=True)
class SndStatus(WireStruct):
    """MSG_SND_STATUS: ``leg``'s via index, in-position and moving flags, and latched error."""

    leg: int
    via: int
    in_pos: bool
    moving: bool
    error: ErrorRecord
    _wire: tuple[int, ...] = field(init=False, repr=False, compare=False)
    instruction: ClassVar[Instruction] = Instruction.SND_STATUS

    def __post_init__(self) -> None:
        if not isinstance(self.error, ErrorRecord):
            raise LocalProtocolError(f"SndStatus.error must be an ErrorRecord, got {self.error!r}")
        self._validate()
        object.__setattr__(self, "in_pos", bool(self.in_pos))
        object.__setattr__(self, "moving", bool(self.moving))


_ALPHA_FIELD = sc.derive(sc.DIRN).fields[-1]
#: the largest ``abs(Dirn.alpha)``, radians (3.1416: pi rounded to the wire's 1e-4 rad), from
#: the schema; the one home of that bound (the command line checks against it)
ALPHA_MAX: float = _ALPHA_FIELD.valids[-1] / ALPHA_UNITS_PER_RAD  # type: ignore[index]


@_bind(sc.DIRN)
@dataclass(frozen=True, slots=True)
class Dirn(WireStruct):
    """MSG_DIRN: set ``leg``'s (or ALL_LEGS') direction of travel ``alpha``, radians.

    ``alpha`` is quantized at construction to the wire's 1e-4 rad (see the module docstring);
    ``alpha_units`` is the int16 that is sent. Allowed: -3.1416..3.1416 rad.
    """

    leg: int
    alpha: float
    _wire: tuple[int, ...] = field(init=False, repr=False, compare=False)
    alpha_units: int = field(init=False, repr=False, compare=False)
    instruction: ClassVar[Instruction] = Instruction.DIRN

    def __post_init__(self) -> None:
        if type(self.alpha) is bool:
            raise LocalProtocolError(f"Dirn.alpha must be a number, not a bool, got {self.alpha!r}")
        try:
            units = round(self.alpha * ALPHA_UNITS_PER_RAD)
        except (TypeError, ValueError, OverflowError):  # not a number, NaN, infinite
            raise LocalProtocolError(self._complaint(_ALPHA_FIELD, self.alpha)) from None
        object.__setattr__(self, "alpha_units", units)
        self._validate()
        object.__setattr__(self, "alpha", units / ALPHA_UNITS_PER_RAD)

    def _complaint(self, f: sc.Field, value: object) -> str:
        if f.name != "alpha_units":
            return WireStruct._complaint(self, f, value)
        return (
            f"Dirn.alpha must be a finite angle in -{ALPHA_MAX}..{ALPHA_MAX} rad "
            f"(sent in 1e-4 rad units), got {self.alpha!r}"
        )

    @classmethod
    def _args(cls, v: tuple[int, ...]) -> tuple[Any, ...]:
        return (v[1], v[2] / ALPHA_UNITS_PER_RAD, v[2])


@_bind(sc.QUIT)
@dataclass(frozen=True, slots=True)
class Quit(WireStruct):
    """MSG_QUIT: the slave stops its legs and quits executing."""

    _wire: tuple[int, ...] = field(init=False, repr=False, compare=False)
    instruction: ClassVar[Instruction] = Instruction.QUIT

    def __post_init__(self) -> None:
        self._validate()


@_bind(sc.ACK)
@dataclass(frozen=True, slots=True)
class Ack(WireStruct):
    """MSG_ACK_CMD: the slave accepted the request whose ``instruction`` this echoes.

    REQ_STATUS is acknowledged by SND_STATUS instead, so only MOVE_LEG, START_LEG, STOP_LEG,
    DIRN and QUIT can be ACKed.
    """

    instruction: Instruction
    _wire: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._validate()
        object.__setattr__(self, "instruction", _INSTRUCTION[self.instruction])


@_bind(sc.NAK)
@dataclass(frozen=True, slots=True)
class Nak(WireStruct):
    """NAK: the slave rejects a request (any instruction byte, even unknown ones) for ``reason``.

    Sent with the ``ctl`` NAK bit set; that bit is set exactly when the message is a Nak.
    ``instruction`` is an :class:`Instruction` when it is one, else the plain byte.
    """

    instruction: int
    reason: NakReason
    _wire: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._validate()
        object.__setattr__(
            self, "instruction", _INSTRUCTION.get(self.instruction, self.instruction)
        )
        object.__setattr__(self, "reason", _REASON[self.reason])

    @classmethod
    def _args(cls, v: tuple[int, ...]) -> tuple[Any, ...]:
        return (_INSTRUCTION.get(v[0], v[0]), _REASON[v[1]])


@dataclass(frozen=True, slots=True)
class Invalid:
    """A frame that passed framing but carries no valid message (PROTOCOL.md section 1).

    Only the decoder makes these; they cannot be encoded. A slave answers a unicast request
    that decoded to ``Invalid`` with :meth:`nak`.
    """

    instruction: int
    reason: NakReason

    def nak(self) -> Nak:
        """The NAK a slave sends back for this."""
        return Nak(self.instruction, self.reason)


Message: TypeAlias = (
    MoveLeg | StartLeg | StopLeg | ReqStatus | SndStatus | Dirn | Quit | Ack | Nak | Invalid
)
#: Messages a master sends (no RSP), by instruction.
REQUESTS: dict[int, type[WireStruct]] = {
    cls.instruction: cls for cls in (MoveLeg, StartLeg, StopLeg, ReqStatus, Dirn, Quit)
}
#: Messages a slave sends (RSP set).
REPLIES: tuple[type[WireStruct], ...] = (Ack, Nak, SndStatus)


def broadcastable(message: object) -> bool:
    """Whether a request may be broadcast: STOP_LEG and DIRN for ALL_LEGS, and QUIT."""
    if isinstance(message, StopLeg | Dirn):
        return message.leg == ALL_LEGS
    return isinstance(message, Quit)


_BOUND: tuple[type[WireStruct], ...] = (ErrorRecord, *REQUESTS.values(), *REPLIES)
for _cls in _BOUND:
    _check_inverse(_cls)
# Every init field of a bound class must be read by its schema (or hold a nested record).
for _cls in _BOUND:
    _read = {f.name.split(".")[0] for f in _cls.LAYOUT.fields} | {"alpha"}
    assert {f.name for f in fields(cast(Any, _cls)) if f.init} <= _read, _cls
del _cls, _read
