"""CDR encoders compiled from the recordings' ``ros2msg`` definitions.

Theory of operation
-------------------
``mcap-ros2-support``'s encoder interprets a definition field by field for every message;
at 16 messages per gait tick that was most of what recording cost. Here each definition is
compiled once, with ``exec``, into one plain function per type that builds the CDR bytes of
a message (a dict, as :mod:`hexotica.record.codec` builds them) in a ``bytearray``: nested
types inlined, a run of primitives of one size in one aligned ``struct`` pack, whole numeric
sequences in one pack. The layout is XCDR1 little-endian
(encapsulation ``00 01 00 00``), what ROS 2's Fast CDR writes: a primitive is aligned to its
size counted from the end of the 4-byte header; a string is a uint32 length (NUL included),
the bytes and a NUL; a sequence is a uint32 count then its elements (no padding when empty).

Only what the definitions in :mod:`hexotica.record.schemas` use is supported (primitives,
strings, unbounded sequences, nested types); anything else raises ``ValueError`` when the
encoder is built. ``tests/record/test_cdr.py`` checks every topic's bytes against
``mcap-ros2-support``'s encoder and decoder.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Callable
from functools import cache
from typing import Any

from hexotica.record import schemas

#: ros2msg primitive -> (struct code, size)
_PRIMITIVE = {
    "bool": ("?", 1), "byte": ("B", 1), "char": ("B", 1), "uint8": ("B", 1), "int8": ("b", 1),
    "int16": ("h", 2), "uint16": ("H", 2), "int32": ("i", 4), "uint32": ("I", 4),
    "int64": ("q", 8), "uint64": ("Q", 8), "float32": ("f", 4), "float64": ("d", 8),
}
_FIELD = re.compile(r"^([\w/]+)(\[\])?\s+(\w+)$")
_HEADER = b"\x00\x01\x00\x00"

Encoder = Callable[[dict[str, Any]], bytes]


def _fields(short: str) -> list[tuple[str, bool, str]]:
    """(type as a short name or primitive, is a sequence, field name) of ``short``."""
    package = short.split("/")[0]
    out = []
    for raw in schemas.text(short).splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        m = _FIELD.match(line)
        if m is None:
            raise ValueError(f"{short}: unsupported field {line!r}")
        kind, seq, name = m.group(1), m.group(2) is not None, m.group(3)
        if kind not in _PRIMITIVE and kind not in ("string",) and "/" not in kind:
            kind = f"{package}/{kind}"
        out.append((kind, seq, name))
    return out


# An op is ("p", struct code, size, expression) for a primitive, or ("c", lines) for code
# that must run in place (strings and sequences, whose length moves the alignment).
_Op = tuple[Any, ...]


def _ops(short: str, var: str, depth: int) -> list[_Op]:
    """The ops that encode the message of type ``short`` held in ``var``, nested types
    inlined (no call per nested message)."""
    out: list[_Op] = []
    for kind, seq, name in _fields(short):
        v = f"{var}[{name!r}]"
        a, x = f"a{depth}", f"x{depth}"
        count = [f"{a} = {v}", "b += _Z[(4 - len(b)) % 4]", f"b += _pack('<I', len({a}))"]
        if kind in _PRIMITIVE and not seq:
            out.append(("p", *_PRIMITIVE[kind], v))
        elif kind in _PRIMITIVE:
            code, size = _PRIMITIVE[kind]
            if code == "B":
                out.append(("c", [f"{a} = bytes({v})", "b += _Z[(4 - len(b)) % 4]",
                                  f"b += _pack('<I', len({a}))", f"b += {a}"]))
            else:
                pad = [f"    b += _Z[(4 - len(b)) % {size}]"] if size > 1 else []
                out.append(("c", [*count, f"if {a}:", *pad,
                                  f"    b += _pack('<%d{code}' % len({a}), *{a})"]))
        elif kind == "string":
            one = ["b += _Z[(4 - len(b)) % 4]", f"s{depth} = {{x}}.encode()",
                   f"b += _pack('<I', len(s{depth}) + 1)", f"b += s{depth}", "b += b'\\0'"]
            if seq:
                out.append(("c", [*count, f"for {x} in {a}:",
                                  *("    " + line.format(x=x) for line in one)]))
            else:
                out.append(("c", [line.format(x=v) for line in one]))
        elif seq:
            body = _render(_ops(kind, x, depth + 1))
            out.append(("c", [*count, f"for {x} in {a}:", *("    " + line for line in body)]))
        else:
            out += _ops(kind, v, depth)
    return out


def _render(ops: list[_Op]) -> list[str]:
    """Source lines for ``ops``: a run of primitives of one size is one pad and one pack."""
    lines: list[str] = []
    i = 0
    while i < len(ops):
        if ops[i][0] == "c":
            lines += ops[i][1]
            i += 1
            continue
        j = i
        while j < len(ops) and ops[j][0] == "p" and ops[j][2] == ops[i][2]:
            j += 1
        run = ops[i:j]
        if run[0][2] > 1:
            lines.append(f"b += _Z[(4 - len(b)) % {run[0][2]}]")
        codes = "".join(op[1] for op in run)
        lines.append(f"b += _pack('<{codes}', {', '.join(op[3] for op in run)})")
        i = j
    return lines or ["pass"]


@cache
def encoder(name: str) -> Encoder:
    """The CDR encoder of type ``name`` (``pkg/msg/Type``): message dict -> bytes."""
    package, _, kind = name.split("/")
    lines = ["def encode(m):", "    b = bytearray(_HEADER)",
             *("    " + line for line in _render(_ops(f"{package}/{kind}", "m", 0))),
             "    return bytes(b)"]
    namespace: dict[str, Any] = {"_pack": struct.pack, "_HEADER": _HEADER,
                                 "_Z": tuple(bytes(n) for n in range(8))}
    exec(compile("\n".join(lines), f"<cdr {name}>", "exec"), namespace)
    encode: Encoder = namespace["encode"]
    return encode
