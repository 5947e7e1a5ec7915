"""CDR encoders compiled from the recordings' ``ros2msg`` definitions.

Theory of operation
-------------------
``mcap-ros2-support``'s encoder interprets a definition field by field for every message;
at 16 messages per gait tick that was most of what recording cost. Here each definition is
compiled once, with ``exec``, into one plain function per type that appends the CDR bytes of
a message (a dict, as :mod:`hexotica.record.codec` builds them) to a ``bytearray``: aligned
``struct`` packs, whole numeric sequences in one pack. The layout is XCDR1 little-endian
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


def _fn(short: str) -> str:
    return "_enc_" + short.replace("/", "_")


def _body(short: str, lines: list[str]) -> None:
    """Append to ``lines`` the source of the function encoding ``short``."""
    lines.append(f"def {_fn(short)}(m, b):")
    for kind, seq, name in _fields(short):
        v = f"m[{name!r}]"
        if kind in _PRIMITIVE:
            code, size = _PRIMITIVE[kind]
            if not seq:
                if size > 1:
                    lines.append(f"    b += _Z[(4 - len(b)) % {size}]")
                lines.append(f"    b += _pack('<{code}', {v})")
            elif code == "B":
                lines += ["    a = bytes(" + v + ")", "    b += _Z[(4 - len(b)) % 4]",
                          "    b += _pack('<I', len(a))", "    b += a"]
            else:
                lines += [f"    a = {v}", "    b += _Z[(4 - len(b)) % 4]",
                          "    b += _pack('<I', len(a))", "    if a:"]
                if size > 1:
                    lines.append(f"        b += _Z[(4 - len(b)) % {size}]")
                lines.append(f"        b += _pack('<%d{code}' % len(a), *a)")
        elif kind == "string":
            one = ["b += _Z[(4 - len(b)) % 4]", "s = x.encode()",
                   "b += _pack('<I', len(s) + 1)", "b += s", "b += b'\\0'"]
            if seq:
                lines += [f"    a = {v}", "    b += _Z[(4 - len(b)) % 4]",
                          "    b += _pack('<I', len(a))", "    for x in a:"]
                lines += ["        " + s for s in one]
            else:
                lines.append(f"    x = {v}")
                lines += ["    " + s for s in one]
        elif seq:
            lines += [f"    a = {v}", "    b += _Z[(4 - len(b)) % 4]",
                      "    b += _pack('<I', len(a))", "    for x in a:",
                      f"        {_fn(kind)}(x, b)"]
        else:
            lines.append(f"    {_fn(kind)}({v}, b)")
    lines.append("")


@cache
def encoder(name: str) -> Encoder:
    """The CDR encoder of type ``name`` (``pkg/msg/Type``): message dict -> bytes."""
    package, _, kind = name.split("/")
    order = [f"{package}/{kind}", *schemas.dependencies(f"{package}/{kind}")]
    lines: list[str] = []
    for short in order:
        _body(short, lines)
    top = _fn(order[0])
    lines += ["def encode(m):", "    b = bytearray(_HEADER)", f"    {top}(m, b)",
              "    return bytes(b)"]
    namespace: dict[str, Any] = {"_pack": struct.pack, "_HEADER": _HEADER,
                                 "_Z": tuple(bytes(n) for n in range(8))}
    exec(compile("\n".join(lines), f"<cdr {name}>", "exec"), namespace)
    encode: Encoder = namespace["encode"]
    return encode
