"""The hardware seam: chip-select + device-register access.

Theory of operation
-------------------
ADC.LIB and MOTOR.LIB talk to the motor control cards through a chip select line and a
device number on that card. :class:`Backend` is exactly that surface and nothing more, so a
real board driver (an SPI/I2C bridge, a GPIO expander, a microcontroller over USB) plugs in by
implementing four methods, and :class:`~hexotica.devices.adc.Adc` and
:class:`~hexotica.devices.motor.Motor` never change.

:class:`~hexotica.devices.sim_backend.SimBackend` is the simulated board behind it. It also
offers a shortcut that the protocol does not require, declared as :class:`JointShortcuts`:
``adc_joint(cs, device)`` and ``motor_joint(cs, device)`` hand an :class:`~hexotica.devices.Adc`
or :class:`~hexotica.devices.Motor` the simulated joint at that address, which it then calls
directly (no address lookup, no dispatch, a native call in the compiled build). A backend
that is not a :class:`JointShortcuts` is used through the four methods of :class:`Backend`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

from hexotica.errors import HexoticaError

if TYPE_CHECKING:
    from hexotica.devices.sim_joint import SimJoint


class DeviceError(HexoticaError):
    """A device access that the backend cannot serve (no such device, a bad word)."""


@runtime_checkable
class Backend(Protocol):
    """What a motor control card offers: 8-bit ADC reads and 8-bit motor words, per (cs, device)."""

    def adc_read(self, cs: int, device: int) -> int:
        """The ADC's current conversion, 0..255."""
        ...

    def adc_reset(self, cs: int) -> None:
        """Pulse the card's ADC reset line (ADC.LIB's "tickle"), starting conversions."""
        ...

    def motor_write(self, cs: int, device: int, word: int) -> None:
        """Latch an 8-bit speed command word (0..255) into a motor driver."""
        ...

    def motor_brake(self, cs: int, device: int, on: bool) -> None:
        """Set or release a motor driver's brake line."""
        ...


@runtime_checkable
class JointShortcuts(Protocol):
    """The optional fast path of a simulated backend (see the module docstring): the joint
    behind an address, for an ADC or a motor to call directly; None where none is wired."""

    def adc_joint(self, cs: int, device: int) -> SimJoint | None:
        """The joint whose pot ADC (cs, device) reads, or None."""
        ...

    def motor_joint(self, cs: int, device: int) -> SimJoint | None:
        """The joint motor (cs, device) drives, or None. The caller guarantees words 0..255."""
        ...
