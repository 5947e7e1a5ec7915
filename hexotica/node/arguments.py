"""The argument rule of the public :class:`~hexotica.node.robot.Robot` calls, stated once.

Theory of operation
-------------------
A call that is handed a value it cannot use raises at once, before anything changes, and says
which argument of which call was wrong:

- A number (``speed``, ``alpha``, ``vx``, ``vy``, ``wz``, ``seconds``) must be a real number:
  an ``int`` or a ``float`` (or any :class:`numbers.Real`, numpy's included), not a ``bool`` and
  not a string. Anything else is a :class:`TypeError`. A string is refused, not converted: the
  robot does not guess what ``"0.03"`` was meant to be, and every number of the API is treated
  alike (``drive("0.03", 0, 0)`` was accepted while ``wait(seconds="1")`` failed deep inside).
- It must be finite: ``nan`` and the infinities are a :class:`ValueError`. (NaN passes no
  comparison, so a bound written as ``x > limit`` lets it through: ``wait(seconds=nan)``
  waited for ever.) Ranges beyond finiteness are each call's own (a foot speed, an angle).
- A count (``steps``) must be an ``int`` (not a ``bool``): :class:`TypeError`; at least 0:
  :class:`ValueError`.
- A name (a gait, a leg) must be a ``str``: :class:`TypeError`.
"""

from __future__ import annotations

import math
import numbers


def number(call: str, name: str, value: object, *, least: float | None = None) -> float:
    """``value`` as a finite float (at least ``least``); TypeError or ValueError naming
    ``call``'s argument ``name`` (see the module docstring)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{call}: {name} must be a number, got {value!r} "
                        f"({type(value).__name__})")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{call}: {name} must be a finite number, got {x}")
    if least is not None and x < least:
        raise ValueError(f"{call}: {name} must be at least {least:g}, got {x:g}")
    return x


def count(call: str, name: str, value: object) -> int:
    """``value`` as an int >= 0; TypeError or ValueError naming the argument."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{call}: {name} must be a whole number, got {value!r} "
                        f"({type(value).__name__})")
    n = int(value)
    if n < 0:
        raise ValueError(f"{call}: {name} must not be negative, got {n}")
    return n


def text(call: str, name: str, value: object) -> str:
    """``value`` if it is a str; TypeError naming the argument."""
    if not isinstance(value, str):
        raise TypeError(f"{call}: {name} must be a str, got {value!r} "
                        f"({type(value).__name__})")
    return value
