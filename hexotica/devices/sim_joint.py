"""A simulated leg joint: DC gear motor behind an 8-bit command word, hard stops, and a pot.

Theory of operation
-------------------
The plant is deliberately small, cheap and deterministic:

- **Driver.** The command word is offset binary around ``zero_word``: the duty
  ``u = (word - zero_word) / full_scale_words`` clipped to -1..1. Inside the dead band
  (``|u| < dead_band``) the motor does not turn; above ``saturation`` it gives no more. Between
  the two, the steady-state speed rises linearly to ``no_load_speed``. The brake line, when set,
  overrides the word and stops the motor with the (shorter) ``brake_time_constant``.
- **Dynamics.** First-order velocity lag: ``dv/dt = (v_target - v) / time_constant``, solved
  in closed form (the drive is held between inputs), so it is stable for any step and the result
  does not depend on how often it is read. Only when a hard stop may be reached on the way does
  it sub-step at ``dt`` (each sub-step still exact) to find where it stopped.
- **Hard stops.** The angle is clamped to ``[min_angle, max_angle]``; hitting a stop kills the
  velocity (an inelastic stop).
- **Pot.** ``count = round((angle - pot_offset) / pot_k)`` plus seeded Gaussian noise of
  ``pot_noise_counts`` sigma, clamped 0..255 (an 8-bit ADC).

Time is pulled, never pushed: the joint has no task. Every read or command first integrates up
to ``clock()`` (the running loop's ``time()`` in practice), so the same plant runs on the real,
precise or virtual clock. Commands take effect from the instant they are given. The clock is
injected, never looked up: a device does not import the runtime. Whoever builds the joint on a
virtual loop may also hand it that loop's clock as its fast clock (a
:class:`~hexotica.virtual_clock.VirtualClock`, whose ``now`` field is the number ``clock()``
returns), which the hot paths read without a call.

Faults (:class:`JointFault`, combinable) stand in for what ERROR.LIB must catch:
BLOCKED (the joint cannot move), POT_DISCONNECTED (the wiper floats to the 0 rail),
DEAD_MOTOR (the driver ignores commands: the joint coasts to rest), RUNAWAY (the motor is
driven at ``runaway_duty`` whatever it is told).
"""

from __future__ import annotations

import enum
import math
import random
from collections.abc import Callable
from dataclasses import dataclass

from hexotica.devices.counts import ADC_MAX
from hexotica.virtual_clock import VirtualClock


class JointFault(enum.Flag):
    """Injectable joint faults; combine with ``|``."""

    NONE = 0
    #: the joint is mechanically jammed: it does not move, whatever the motor does
    BLOCKED = enum.auto()
    #: the pot's wiper is open: the ADC reads the 0 rail
    POT_DISCONNECTED = enum.auto()
    #: the motor driver ignores commands (and the brake): the joint coasts to rest
    DEAD_MOTOR = enum.auto()
    #: the motor is driven at ``runaway_duty`` with no command ("moves with no command")
    RUNAWAY = enum.auto()


@dataclass(frozen=True)
class JointParams:
    """Parameters of one joint; the defaults are a small hobby gear motor on a ~30 cm leg."""

    #: the command word meaning zero speed (offset binary)
    zero_word: int = 128
    #: words from zero to full duty (127: word 255 is full forward, words 0 and 1 full reverse)
    full_scale_words: int = 127
    #: duty fraction below which the motor does not turn (static friction, driver dead band)
    dead_band: float = 0.05
    #: duty fraction above which the motor gives no more speed
    saturation: float = 0.95
    #: steady joint speed at (or above) saturation, rad/s
    no_load_speed: float = 6.0
    #: velocity lag of motor and gearbox, s
    time_constant: float = 0.020
    #: velocity lag with the brake set, s
    brake_time_constant: float = 0.004
    #: hard stops, rad
    min_angle: float = -1.6
    max_angle: float = 1.6
    #: pot conversion, rad per count and rad at count 0 (Adc k and offset for this joint)
    pot_k: float = 4.712389 / 255  # a 270 degree pot over the full 8 bits
    pot_offset: float = -128 * (4.712389 / 255)  # 0 rad reads as count 128
    #: sigma of the pot's noise, counts (0 for a noiseless pot)
    pot_noise_counts: float = 0.5
    #: duty a RUNAWAY motor is driven at
    runaway_duty: float = 0.5
    #: angle at power-on, rad
    initial_angle: float = 0.0
    #: integration sub-step, s
    dt: float = 0.0005

    def __post_init__(self) -> None:
        if not self.min_angle < self.max_angle:
            raise ValueError("min_angle must be below max_angle")
        if not 0.0 <= self.dead_band < self.saturation <= 1.0:
            raise ValueError("need 0 <= dead_band < saturation <= 1")
        if self.time_constant <= 0 or self.brake_time_constant <= 0 or self.dt <= 0:
            raise ValueError("time constants and dt must be positive")
        if self.full_scale_words <= 0 or not 0 <= self.zero_word <= 255:
            raise ValueError("need full_scale_words > 0 and zero_word 0..255")
        if self.pot_k == 0:
            raise ValueError("pot_k must be non-zero")

    def steady_speed(self, duty: float) -> float:
        """The speed the motor settles at for a duty -1..1 (dead band and saturation applied)."""
        mag = abs(duty)
        if mag < self.dead_band:
            return 0.0
        frac = min(1.0, (mag - self.dead_band) / (self.saturation - self.dead_band))
        return math.copysign(frac * self.no_load_speed, duty)


class SimJoint:
    """One simulated joint, integrated lazily up to ``clock()`` (see the module docstring).

    The hot path (:meth:`pot_count`, :meth:`command`, :meth:`advance`) keeps to plain floats
    and booleans: the fault flags are mirrored into four booleans when they change, the target
    speed of each of the 256 words is computed once, and the pot's Gaussian noise is drawn
    inline with :meth:`random.Random.gauss`'s own algorithm (Box-Muller, its second value
    kept for the next call), so the numbers are those of
    :class:`~hexotica.devices.sim_joint_reference.ReferenceJoint` to the bit, given a
    ``rng`` that only this joint draws from.
    """

    def __init__(self, params: JointParams, rng: random.Random,
                 clock: Callable[[], float], fast_clock: VirtualClock | None = None) -> None:
        self.params = params
        self._rng = rng
        self._random = rng.random
        self._clock = clock
        # a virtual loop's clock is read as a field, not called (the same number)
        self._vclock = fast_clock
        self._t = clock()
        self._angle = min(max(params.initial_angle, params.min_angle), params.max_angle)
        self._velocity = 0.0
        self._word = params.zero_word
        self._brake = False
        self._faults = JointFault.NONE
        # the fault flags as booleans (enum.Flag membership costs about a microsecond a test)
        self._blocked = False
        self._pot_open = False
        self._no_drive = False  # DEAD_MOTOR or RUNAWAY: the brake line does nothing
        self._runaway = False
        self._target = 0.0
        self._tau = params.time_constant
        self._brake_tau = params.brake_time_constant
        self._lo = params.min_angle
        self._hi = params.max_angle
        self._dt = params.dt
        self._pot_k = params.pot_k
        self._pot_offset = params.pot_offset
        self._sigma = params.pot_noise_counts
        # the second Box-Muller value, kept for the next read while _has_next (a plain float
        # and a flag, not an Optional: the compiled build keeps both unboxed)
        self._gauss_next = 0.0
        self._has_next = False
        self._decay_run = math.exp(-params.dt / params.time_constant)
        self._decay_brake = math.exp(-params.dt / params.brake_time_constant)
        #: the steady speed each word 0..255 asks for (no fault, no brake)
        self._word_speed = [self._speed_for_word(w) for w in range(256)]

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
        vclock = self._vclock
        now = vclock.now if vclock is not None else self._clock()
        if now > self._t:
            self._advance_to(now)
        if self._pot_open:
            return 0
        angle = self._angle
        sigma = self._sigma
        if sigma > 0:
            # random.Random.gauss(0.0, sigma), inline: the same two draws, the same arithmetic
            if self._has_next:
                z = self._gauss_next
                self._has_next = False
            else:
                draw = self._random
                x2pi = draw() * math.tau
                g2rad = math.sqrt(-2.0 * math.log(1.0 - draw()))
                z = math.cos(x2pi) * g2rad
                self._gauss_next = math.sin(x2pi) * g2rad
                self._has_next = True
            angle += (0.0 + z * sigma) * self._pot_k
        # adc.count_for, inline
        raw = (angle - self._pot_offset) / self._pot_k
        if raw != raw:  # NaN reads as the 0 rail
            return 0
        if raw >= ADC_MAX:
            return ADC_MAX
        if raw <= 0:
            return 0
        # adc.round_half_even(raw), inline (a call costs the pure PD tick more than the rounding)
        count = int(raw)
        frac = raw - count
        if frac > 0.5 or (frac == 0.5 and count & 1):
            count += 1
        return count

    # -- inputs --------------------------------------------------------------------------

    def command(self, word: int) -> None:
        """Latch a motor word (0..255); it acts from now on."""
        vclock = self._vclock
        now = vclock.now if vclock is not None else self._clock()
        if now > self._t:
            self._advance_to(now)
        self._word = word
        if self._runaway or self._no_drive or self._brake:
            self._retarget()
        elif 0 <= word <= 255:
            self._target = self._word_speed[word]
        else:
            self._target = self._speed_for_word(word)

    def set_brake(self, on: bool) -> None:
        self.advance()
        self._brake = on
        self._retarget()

    def inject(self, fault: JointFault) -> None:
        """Add ``fault`` (one or several flags) from now on."""
        self.advance()
        self._set_faults(self._faults | fault)
        if JointFault.BLOCKED in fault:
            self._velocity = 0.0
        self._retarget()

    def clear(self, fault: JointFault | None = None) -> None:
        """Remove ``fault``, or every fault when None."""
        self.advance()
        self._set_faults(JointFault.NONE if fault is None else self._faults & ~fault)
        self._retarget()

    def set_angle(self, angle: float) -> None:
        """Move the joint by hand (tests, resets); velocity becomes zero."""
        self.advance()
        self._angle = min(max(angle, self._lo), self._hi)
        self._velocity = 0.0

    # -- integration ---------------------------------------------------------------------

    def _set_faults(self, faults: JointFault) -> None:
        self._faults = faults
        self._blocked = JointFault.BLOCKED in faults
        self._pot_open = JointFault.POT_DISCONNECTED in faults
        self._runaway = JointFault.RUNAWAY in faults
        self._no_drive = self._runaway or JointFault.DEAD_MOTOR in faults

    def _speed_for_word(self, word: int) -> float:
        p = self.params
        duty = (word - p.zero_word) / p.full_scale_words
        return p.steady_speed(max(-1.0, min(1.0, duty)))

    def _retarget(self) -> None:
        if self._runaway:
            p = self.params
            self._target = p.steady_speed(p.runaway_duty)
        elif self._no_drive or self._brake:
            self._target = 0.0
        else:
            self._target = self._speed_for_word(self._word)

    def advance(self) -> None:
        """Integrate from the last update up to ``clock()``."""
        vclock = self._vclock
        now = vclock.now if vclock is not None else self._clock()
        if now > self._t:
            self._advance_to(now)

    def _advance_to(self, now: float) -> None:
        span = now - self._t
        if span <= 0.0:
            return
        if self._blocked:
            self._t = now
            return
        if self._brake and not self._no_drive:
            tau, full_decay = self._brake_tau, self._decay_brake
        else:
            tau, full_decay = self._tau, self._decay_run
        target, v, angle = self._target, self._velocity, self._angle
        lo, hi = self._lo, self._hi
        if v * target >= 0.0:
            # Fast path, exact: with v and target on one side of zero the angle moves one way,
            # so if the closed-form end point is inside the stops no stop was touched on the way.
            decay = math.exp(-span / tau)
            end = angle + target * span + (v - target) * tau * (1.0 - decay)
            if lo < end < hi:
                v = target + (v - target) * decay
                if target == 0.0 and abs(v) < 1e-9:
                    v = 0.0  # at rest
                self._angle = end
                self._velocity = v
                self._t = now
                return
        dt = self._dt
        steps = int(span / dt)
        rest = span - steps * dt
        full_gain = tau * (1.0 - full_decay)  # integral of the decay over one dt
        for i in range(steps + 1):
            if i < steps:
                h, decay, gain = dt, full_decay, full_gain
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
        self._velocity = v
        self._angle = angle
        self._t = now
