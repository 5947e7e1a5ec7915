"""Checks for TOML values, each naming the key's dotted path and what is allowed.

Each checker takes ``(value, path)`` and returns the checked value or raises
:class:`RobotDescriptionError`; :func:`table` applies a schema (key -> checker) to a table and
refuses unknown and missing keys. Used by :mod:`hexotica.control.description`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from enum import Enum
from typing import Any

from hexotica.errors import HexoticaError


class RobotDescriptionError(HexoticaError):
    """A robot description that cannot be used; the message names the key and what is allowed."""


Check = Callable[[Any, str], Any]


def fail(path: str, allowed: str, got: Any) -> RobotDescriptionError:
    return RobotDescriptionError(f"{path}: expected {allowed}, got {got!r}")


def number(
    lo: float | None = None,
    hi: float | None = None,
    *,
    open_lo: bool = False,
    nonzero: bool = False,
) -> Check:
    """A finite number in the range; NaN and the infinities never pass (NaN compares false)."""
    lo_s = "" if lo is None else f"{'>' if open_lo else '>='} {lo}"
    hi_s = "" if hi is None else f"<= {hi}"
    allowed = (
        "a finite "
        + ("non-zero " if nonzero else "")
        + "number"
        + (f" {lo_s}" if lo_s else "")
        + (f" and {hi_s}" if hi_s else "")
    )

    def check(v: Any, path: str) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise fail(path, allowed, v)
        f = float(v)
        if not math.isfinite(f) or (nonzero and f == 0.0):
            raise fail(path, allowed, v)
        if lo is not None and (f <= lo if open_lo else f < lo):
            raise fail(path, allowed, v)
        if hi is not None and f > hi:
            raise fail(path, allowed, v)
        return f

    return check


def integer(lo: int, hi: int, *, nonzero: bool = False) -> Check:
    allowed = f"a{' non-zero' if nonzero else 'n'} integer {lo}..{hi}"

    def check(v: Any, path: str) -> int:
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise fail(path, allowed, v)
        if nonzero and v == 0:
            raise fail(path, allowed, v)
        return v

    return check


def array(n: int, item: Check) -> Check:
    def check(v: Any, path: str) -> tuple[Any, ...]:
        if not isinstance(v, list) or len(v) != n:
            raise fail(path, f"an array of {n}", v)
        return tuple(item(x, f"{path}[{i}]") for i, x in enumerate(v))

    return check


def enum_of(cls: type[Enum]) -> Check:
    def check(v: Any, path: str) -> Enum:
        names = [m.value for m in cls]
        if v not in names:
            raise fail(path, "one of " + ", ".join(names), v)
        return cls(v)

    return check


def table(v: Any, path: str, schema: Mapping[str, Check]) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise fail(path, "a table", v)
    unknown = sorted(set(v) - set(schema))
    if unknown:
        key = f"{path}.{unknown[0]}" if path else unknown[0]
        raise RobotDescriptionError(f"{key}: unknown key; allowed here: {', '.join(schema)}")
    out = {}
    for key, check in schema.items():
        where = f"{path}.{key}" if path else key
        if key not in v:
            raise RobotDescriptionError(f"{where}: missing")
        out[key] = check(v[key], where)
    return out
