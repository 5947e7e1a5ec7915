"""The joint plant and its backend as they were before the fast path, kept as a yardstick.

:class:`ReferenceJoint` is :class:`~hexotica.devices.sim_joint.SimJoint` and
:class:`ReferenceBackend` is :class:`~hexotica.devices.sim_backend.SimBackend` as main had them
(commit 13a65a4): ``enum.Flag`` membership tests on every call, the speed recomputed from the
word on every command, ``random.gauss``, every read and write dispatched through the backend's
address tables. The fast path must give the same numbers, to the bit; the tests and
``hexotica bench walk`` run both side by side. Nothing else imports this module.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable

from hexotica.devices.backend import DeviceError
from hexotica.devices.counts import count_for
from hexotica.devices.sim_joint import JointFault, JointParams
from hexotica.virtual_clock import VirtualClock


class ReferenceJoint:
    """The joint plant as it was before the fast path (kept verbatim, see the module docstring)."""

    def __init__(self, params: JointParams, rng: random.Random,
                 clock: Callable[[], float], fast_clock: VirtualClock | None = None) -> None:
        # SimJoint's signature, so that it stands in for one; the old plant calls its clock
        self.params = params
        self._rng = rng
        self._clock = clock
        self._t = clock()
        self._angle = min(max(params.initial_angle, params.min_angle), params.max_angle)
        self._velocity = 0.0
        self._word = params.zero_word
        self._brake = False
        self._faults = JointFault.NONE
        self._target = 0.0
        self._decay_run = math.exp(-params.dt / params.time_constant)
        self._decay_brake = math.exp(-params.dt / params.brake_time_constant)

    # -- what the world sees -------------------------------------------------------------

    @property
    def angle(self) -> float:
        """The true joint angle, rad (no quantisation, no noise)."""
        self.advance()
        return self._angle

    @property
    def velocity(self) -> float:
        """The true joint velocity, rad/s."""
        self.advance()
        return self._velocity

    @property
    def word(self) -> int:
        """The motor word last commanded."""
        return self._word

    @property
    def braked(self) -> bool:
        return self._brake

    @property
    def faults(self) -> JointFault:
        return self._faults

    def pot_count(self) -> int:
        """One ADC conversion of the pot, 0..255."""
        self.advance()
        p = self.params
        if JointFault.POT_DISCONNECTED in self._faults:
            return 0
        angle = self._angle
        if p.pot_noise_counts > 0:
            angle += self._rng.gauss(0.0, p.pot_noise_counts) * p.pot_k
        return count_for(angle, p.pot_k, p.pot_offset)

    # -- inputs --------------------------------------------------------------------------

    def command(self, word: int) -> None:
        """Latch a motor word (0..255); it acts from now on."""
        self.advance()
        self._word = word
        self._retarget()

    def set_brake(self, on: bool) -> None:
        self.advance()
        self._brake = on
        self._retarget()

    def inject(self, fault: JointFault) -> None:
        """Add ``fault`` (one or several flags) from now on."""
        self.advance()
        self._faults |= fault
        if JointFault.BLOCKED in fault:
            self._velocity = 0.0
        self._retarget()

    def clear(self, fault: JointFault | None = None) -> None:
        """Remove ``fault``, or every fault when None."""
        self.advance()
        self._faults = JointFault.NONE if fault is None else self._faults & ~fault
        self._retarget()

    def set_angle(self, angle: float) -> None:
        """Move the joint by hand (tests, resets); velocity becomes zero."""
        self.advance()
        p = self.params
        self._angle = min(max(angle, p.min_angle), p.max_angle)
        self._velocity = 0.0

    # -- integration ---------------------------------------------------------------------

    def _retarget(self) -> None:
        p = self.params
        f = self._faults
        if JointFault.RUNAWAY in f:
            self._target = p.steady_speed(p.runaway_duty)
        elif JointFault.DEAD_MOTOR in f or self._brake:
            self._target = 0.0
        else:
            duty = (self._word - p.zero_word) / p.full_scale_words
            self._target = p.steady_speed(max(-1.0, min(1.0, duty)))

    def advance(self) -> None:
        """Integrate from the last update up to ``clock()``."""
        now = self._clock()
        span = now - self._t
        if span <= 0.0:
            return
        p = self.params
        if JointFault.BLOCKED in self._faults:
            self._t = now
            return
        braking = self._brake and not self._faults & (JointFault.RUNAWAY | JointFault.DEAD_MOTOR)
        tau = p.brake_time_constant if braking else p.time_constant
        full_decay = self._decay_brake if braking else self._decay_run
        target, v, angle = self._target, self._velocity, self._angle
        lo, hi = p.min_angle, p.max_angle
        if v * target >= 0.0:
            # Fast path, exact: with v and target on one side of zero the angle moves one way,
            # so if the closed-form end point is inside the stops no stop was touched on the way.
            decay = math.exp(-span / tau)
            end = angle + target * span + (v - target) * tau * (1.0 - decay)
            if lo < end < hi:
                v = target + (v - target) * decay
                if target == 0.0 and abs(v) < 1e-9:
                    v = 0.0  # at rest
                self._angle, self._velocity, self._t = end, v, now
                return
        steps = int(span / p.dt)
        rest = span - steps * p.dt
        full_gain = tau * (1.0 - full_decay)  # integral of the decay over one dt
        for i in range(steps + 1):
            if i < steps:
                h, decay, gain = p.dt, full_decay, full_gain
            elif rest > 0.0:
                h = rest
                decay = math.exp(-h / tau)
                gain = tau * (1.0 - decay)
            else:
                break
            # exact solution of dv/dt = (target - v)/tau over h, and of its integral
            angle += target * h + (v - target) * gain
            v = target + (v - target) * decay
            if angle >= hi:
                angle, v = hi, min(v, 0.0)
                if target >= 0.0:
                    break  # pressed against the stop: it stays there until an input changes
            elif angle <= lo:
                angle, v = lo, max(v, 0.0)
                if target <= 0.0:
                    break
            if target == 0.0 and abs(v) < 1e-9:
                v = 0.0
                break  # at rest: nothing more can happen until an input changes
        self._velocity, self._angle, self._t = v, angle, now


class ReferenceBackend:
    """A simulated set of motor control cards whose devices are :class:`ReferenceJoint` s.

    Reads and writes to an address that no joint was added at raise :class:`DeviceError`
    (on a real card they would read a floating bus; in a simulation it is a wiring bug).
    """

    def __init__(self) -> None:
        self._adcs: dict[tuple[int, int], ReferenceJoint] = {}
        self._motors: dict[tuple[int, int], ReferenceJoint] = {}
        #: how many times each chip select's ADC reset line was pulsed
        self.resets: dict[int, int] = {}

    def add_joint(self, cs: int, adc_device: int, motor_device: int, joint: ReferenceJoint) -> None:
        """Wire ``joint``'s pot to ADC (cs, adc_device) and its motor to (cs, motor_device)."""
        for table, device, what in ((self._adcs, adc_device, "ADC"),
                                    (self._motors, motor_device, "motor")):
            if (cs, device) in table:
                raise DeviceError(f"{what} cs {cs} device {device} is already wired")
        self._adcs[cs, adc_device] = joint
        self._motors[cs, motor_device] = joint

    def joint_at_adc(self, cs: int, device: int) -> ReferenceJoint:
        """The joint whose pot is read at (cs, device)."""
        try:
            return self._adcs[cs, device]
        except KeyError:
            raise DeviceError(f"no ADC at cs {cs} device {device}") from None

    def joint_at_motor(self, cs: int, device: int) -> ReferenceJoint:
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
