"""The simulated motor control cards: a :class:`~hexotica.devices.backend.Backend` over joints.

:class:`SimBackend` routes each (chip select, device) to a
:class:`~hexotica.devices.sim_joint.SimJoint`, whose pot answers ADC reads and whose motor takes
the command words. One joint owns two addresses, its pot's ADC device and its motor device.
"""

from __future__ import annotations

from hexotica.devices.backend import DeviceError
from hexotica.devices.sim_joint import SimJoint


class SimBackend:
    """A simulated set of motor control cards whose devices are :class:`SimJoint` s.

    Reads and writes to an address that no joint was added at raise :class:`DeviceError`
    (on a real card they would read a floating bus; in a simulation it is a wiring bug).
    """

    def __init__(self) -> None:
        self._adcs: dict[tuple[int, int], SimJoint] = {}
        self._motors: dict[tuple[int, int], SimJoint] = {}
        #: how many times each chip select's ADC reset line was pulsed
        self.resets: dict[int, int] = {}

    def add_joint(self, cs: int, adc_device: int, motor_device: int, joint: SimJoint) -> None:
        """Wire ``joint``'s pot to ADC (cs, adc_device) and its motor to (cs, motor_device)."""
        for table, device, what in ((self._adcs, adc_device, "ADC"),
                                    (self._motors, motor_device, "motor")):
            if (cs, device) in table:
                raise DeviceError(f"{what} cs {cs} device {device} is already wired")
        self._adcs[cs, adc_device] = joint
        self._motors[cs, motor_device] = joint

    def joint_at_adc(self, cs: int, device: int) -> SimJoint:
        """The joint whose pot is read at (cs, device)."""
        try:
            return self._adcs[cs, device]
        except KeyError:
            raise DeviceError(f"no ADC at cs {cs} device {device}") from None

    def joint_at_motor(self, cs: int, device: int) -> SimJoint:
        """The joint whose motor is driven at (cs, device)."""
        try:
            return self._motors[cs, device]
        except KeyError:
            raise DeviceError(f"no motor at cs {cs} device {device}") from None

    def adc_read(self, cs: int, device: int) -> int:
        return self.joint_at_adc(cs, device).pot_count()

    def adc_reset(self, cs: int) -> None:
        self.resets[cs] = self.resets.get(cs, 0) + 1

    def motor_write(self, cs: int, device: int, word: int) -> None:
        if not 0 <= word <= 255:
            raise DeviceError(f"motor word {word} at cs {cs} device {device} is not 0..255")
        self.joint_at_motor(cs, device).command(word)

    def motor_brake(self, cs: int, device: int, on: bool) -> None:
        self.joint_at_motor(cs, device).set_brake(on)

    def adc_joint(self, cs: int, device: int) -> SimJoint | None:
        """The joint whose pot ADC (cs, device) reads, or None if none is wired there."""
        return self._adcs.get((cs, device))

    def motor_joint(self, cs: int, device: int) -> SimJoint | None:
        """The joint motor (cs, device) drives, or None if none is wired there. The caller
        guarantees words 0..255 (:class:`~hexotica.devices.Motor` clamps them)."""
        return self._motors.get((cs, device))
