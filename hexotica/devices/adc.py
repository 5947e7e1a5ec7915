"""ADC.LIB: an 8-bit ADC channel read in the caller's units.

``value = count * k + offset``; for the leg pots the units are radians. The conversion is the
seed's; the reset pulse that ``adc_init`` gives belongs to the :class:`Backend`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from hexotica.devices.backend import Backend, JointShortcuts
from hexotica.devices.counts import ADC_MAX, count_for, round_half_even

if TYPE_CHECKING:
    from hexotica.devices.sim_joint import SimJoint

__all__ = ["ADC_MAX", "Adc", "count_for", "round_half_even"]


class Adc:
    """One ADC device on a motor control card (seed ``adc_device`` / ``adc_init``).

    Construction pulses the card's reset line, as ``adc_init`` does. ``k`` must be non-zero
    and finite (it may be negative: a pot wired the other way round).
    """

    def __init__(self, backend: Backend, cs: int, device: int, k: float, offset: float) -> None:
        if not math.isfinite(k) or k == 0.0:
            raise ValueError(f"ADC conversion factor k must be finite and non-zero, got {k}")
        if not math.isfinite(offset):
            raise ValueError(f"ADC offset must be finite, got {offset}")
        self.backend = backend
        self.cs = cs
        self.device = device
        self.k = k
        self.offset = offset
        backend.adc_reset(cs)
        # a simulated backend's joint at this address, called directly (see backend.py)
        self._joint: SimJoint | None = (
            backend.adc_joint(cs, device) if isinstance(backend, JointShortcuts) else None)

    def read_count(self) -> int:
        """The raw conversion, 0..255."""
        joint = self._joint
        if joint is not None:
            return joint.pot_count()
        return self.backend.adc_read(self.cs, self.device)

    def read_value(self) -> float:
        """One conversion in the caller's units (seed ``adc_read_value``)."""
        joint = self._joint
        if joint is not None:
            return joint.pot_count() * self.k + self.offset
        return self.backend.adc_read(self.cs, self.device) * self.k + self.offset

    def read_smooth(self, n: int) -> float:
        """The mean of ``n`` conversions (seed ``adc_read_smooth``: a box-car low-pass filter)."""
        if n < 1:
            raise ValueError(f"read_smooth needs at least one sample, got {n}")
        total = 0
        for _ in range(n):
            total += self.read_count()
        return total / n * self.k + self.offset

    def to_count(self, value: float) -> int:
        """The count nearest to ``value``, clamped to 0..255 (the inverse of the conversion)."""
        return count_for(value, self.k, self.offset)
