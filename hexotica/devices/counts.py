"""The 8-bit counts of the motor control cards, and their rounding: a leaf that the ADC, the
motor driver and the simulated joint share (it imports nothing of ours).

The ADC converts to a count 0..:data:`ADC_MAX`; a motor driver latches a word 0..:data:`WORD_MAX`.
Both round to the nearest count, ties to even, as Python's ``round``; :func:`round_half_even`
does it in a few instructions for the 1 kHz paths, and :func:`count_for` is the pot's
conversion from a value to its clamped count.
"""

from __future__ import annotations

import math
from typing import Final

__all__ = ["ADC_MAX", "WORD_MAX", "count_for", "round_half_even"]

#: the largest count an 8-bit converter returns
ADC_MAX: Final = 255
#: the largest motor command word
WORD_MAX: Final = 255


def count_for(value: float, k: float, offset: float) -> int:
    """``round((value - offset) / k)`` clamped to 0..255; NaN reads as 0 (a rail)."""
    raw = (value - offset) / k
    if math.isnan(raw):
        return 0
    if raw >= ADC_MAX:
        return ADC_MAX
    if raw <= 0:
        return 0
    return round_half_even(raw)


def round_half_even(x: float) -> int:
    """``round(x)`` (ties to even) for a finite ``x`` from 0 to 2**52, to the bit.

    The 1 kHz paths (a pot's count, a motor's word) round three times per leg and tick; in
    the compiled build the builtin costs a method lookup and a call each time, this costs a
    few instructions. Exact: ``int`` truncates, which is the floor for ``x >= 0``, and
    ``x - n`` is then exact (Sterbenz), so the tie test sees the true fraction.
    """
    n = int(x)
    frac = x - n
    if frac > 0.5 or (frac == 0.5 and n & 1):
        n += 1
    return n
