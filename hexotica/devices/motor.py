"""MOTOR.LIB: a speed command converted to an 8-bit motor word, plus the brake line.

``word = clamp(round(k * speed + offset), 0, 255)``. With the usual ``offset = 128`` this is
offset binary: 128 is zero speed, 255 full forward, 0 full reverse (see docs/devices.md). The
clamp is made visible (:attr:`MotorCommand.limited`) so that the leg controller can latch
ERR_MTR_SPD_LTD.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

from hexotica.devices.backend import Backend, JointShortcuts
from hexotica.devices.counts import WORD_MAX, round_half_even

if TYPE_CHECKING:
    from hexotica.devices.sim_joint import SimJoint

__all__ = ["WORD_MAX", "Motor", "MotorCommand"]


class MotorCommand(NamedTuple):
    """What :meth:`Motor.set_speed` wrote."""

    #: the 8-bit word latched into the driver
    word: int
    #: True when the requested speed was outside what a word can say and was clamped
    limited: bool


class Motor:
    """One motor driver on a motor control card (seed ``motor_device`` / ``motor_init``).

    ``k`` (words per unit of speed, non-zero; negative for a motor wired reversed) and
    ``offset`` (the word for zero speed, 0..255) are integers, as in the seed.
    """

    def __init__(self, backend: Backend, cs: int, device: int, k: int, offset: int) -> None:
        if k == 0:
            raise ValueError("motor conversion factor k must be non-zero")
        if not 0 <= offset <= WORD_MAX:
            raise ValueError(f"motor offset must be a word 0..{WORD_MAX}, got {offset}")
        self.backend = backend
        self.cs = cs
        self.device = device
        self.k = k
        self.offset = offset
        # a simulated backend's joint at this address, called directly (see backend.py)
        self._joint: SimJoint | None = (
            backend.motor_joint(cs, device) if isinstance(backend, JointShortcuts) else None)
        # every command this motor can give, made once (set_speed runs at 1 kHz per joint)
        self._commands = [MotorCommand(w, False) for w in range(WORD_MAX + 1)]
        self._high = MotorCommand(WORD_MAX, True)
        self._low = MotorCommand(0, True)
        self._nan = MotorCommand(offset, True)
        #: the last command written (the zero word, brake off, until the first one)
        self.last = MotorCommand(offset, False)
        self.braked = False

    @property
    def max_speed(self) -> float:
        """The largest ``|speed|`` that is not clamped in either direction."""
        return min(self.offset, WORD_MAX - self.offset) / abs(self.k)

    def word_for(self, speed: float) -> MotorCommand:
        """The word for ``speed`` without writing it. NaN gives the zero word, limited."""
        if math.isnan(speed):
            return self._nan
        raw = self.k * speed + self.offset
        if raw > WORD_MAX:
            return self._high
        if raw < 0:
            return self._low
        # round() can only carry raw up to the rails, never past them, so no clamp here.
        return self._commands[round_half_even(raw)]

    def set_speed(self, speed: float) -> MotorCommand:
        """Write the word for ``speed`` and release the brake (seed ``motor_set_speed``).

        The word goes out before the brake is released, so the driver never runs on a stale word.
        """
        self.drive(speed)
        return self.last

    def drive(self, speed: float) -> bool:
        """:meth:`set_speed` for the PD tick (1 kHz per joint): the same write, the same
        :attr:`last`; returns only whether the speed was clamped (``limited``)."""
        # word_for, inline, the word kept as a plain int
        raw = self.k * speed + self.offset
        if raw > WORD_MAX:
            cmd, word, limited = self._high, WORD_MAX, True
        elif raw < 0:
            cmd, word, limited = self._low, 0, True
        elif raw != raw:  # NaN
            cmd, word, limited = self._nan, self.offset, True
        else:
            # round_half_even(raw), inline (a call costs the pure PD tick more than the rounding)
            word = int(raw)
            frac = raw - word
            if frac > 0.5 or (frac == 0.5 and word & 1):
                word += 1
            cmd, limited = self._commands[word], False
        joint = self._joint
        if joint is not None:
            joint.command(word)
        else:
            self.backend.motor_write(self.cs, self.device, word)
        if self.braked:
            self.backend.motor_brake(self.cs, self.device, False)
            self.braked = False
        self.last = cmd
        return limited

    def stop(self) -> None:
        """Set the brake line and command zero speed (seed ``motor_stop``).

        "Speed bits 0" in the seed is read as the zero-speed word, ``offset``: with offset
        binary a literal 0 would be full reverse the moment the brake is released.
        """
        self.backend.motor_brake(self.cs, self.device, True)
        self.braked = True
        self.backend.motor_write(self.cs, self.device, self.offset)
        self.last = self._commands[self.offset]
