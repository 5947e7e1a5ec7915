"""The hardware seam: chip-select + device-register access.

Theory of operation
-------------------
ADC.LIB and MOTOR.LIB talk to the motor control cards through a chip select line and a
device number on that card. :class:`Backend` is exactly that surface and nothing more, so a
real board driver (an SPI/I2C bridge, a GPIO expander, a microcontroller over USB) plugs in by
implementing four methods, and :class:`~hexotica.devices.adc.Adc` and
:class:`~hexotica.devices.motor.Motor` never change.

:class:`~hexotica.devices.sim_backend.SimBackend` is the simulated board behind it.

A backend may also offer a fast seam, two optional methods that the protocol does not require:
``adc_reader(cs, device)`` returning a no-argument callable that reads that ADC, and
``motor_writer(cs, device)`` returning a one-argument callable that latches a word (0..255,
already checked by the caller) into that motor; either may return None for an address it
does not serve. :func:`direct_reader` and :func:`direct_writer` pick the fast callable when
there is one and the four-method surface otherwise, so a real board driver needs nothing new.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

from hexotica.errors import HexoticaError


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


def direct_reader(backend: Backend, cs: int, device: int) -> Callable[[], int]:
    """A callable reading ADC (cs, device): the backend's own ``adc_reader`` if it offers one
    for that address, else ``backend.adc_read(cs, device)``."""
    offer: Callable[[int, int], Callable[[], int] | None] | None = getattr(
        backend, "adc_reader", None)
    fast = offer(cs, device) if offer is not None else None
    if fast is not None:
        return fast

    def read() -> int:
        return backend.adc_read(cs, device)

    return read


def direct_writer(backend: Backend, cs: int, device: int) -> Callable[[int], None]:
    """A callable writing a word 0..255 to motor (cs, device): the backend's own
    ``motor_writer`` if it offers one for that address, else ``backend.motor_write``."""
    offer: Callable[[int, int], Callable[[int], None] | None] | None = getattr(
        backend, "motor_writer", None)
    fast = offer(cs, device) if offer is not None else None
    if fast is not None:
        return fast

    def write(word: int) -> None:
        backend.motor_write(cs, device, word)

    return write
