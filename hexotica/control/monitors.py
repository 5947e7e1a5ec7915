"""ERROR.LIB's monitors: symptoms of a failing joint, detected from the pots and the commands.

Theory of operation
-------------------
Each joint has a :class:`JointMonitor`, fed once per trajectory tick (``leg_handler``) with the
time, the filtered pot angle and the speed last commanded to its motor (0 when braked). It
answers with the error code of a symptom that has persisted long enough, or None:

- ERR_ANG_NO_CHG: commanded at ``command_threshold`` or more, continuously, for ``window``
  seconds without the angle moving ``angle_change`` (progress re-arms the window). Catches a
  blocked joint, a dead motor, and a pot stuck in range.
- ERR_ANG_CHG_NO_CMD: commanded below ``idle_threshold`` (or braked) for more than ``settle``
  seconds (the motor's coast after a stop), and the angle then moves ``angle_change`` away from
  where it settled. Catches a runaway motor or a joint pushed by hand.
- ERR_ANG_OUT_OF_RNG: the angle is outside the joint's range (a disconnected pot reads a rail,
  which the ranges of robot.toml keep outside every joint's range).

The thresholds sit well above the pots' 8-bit quantisation and noise (0.0125 rad per count,
about half a count of noise before the leg's low-pass filter), and the window well above the
time a healthy joint takes to move ``angle_change`` at ``command_threshold``: so a healthy walk
never trips them (tests/control/test_monitors.py walks for several seconds to show it).
ERR_MTR_SPD_LTD and ERR_POS_OUT_OF_RNG concern the whole leg and are checked by the leg itself.
"""

from __future__ import annotations

from hexotica.control.description import MonitorParams
from hexotica.proto import ErrorCode


class JointMonitor:
    """The per-joint state of the three angle monitors (module docstring)."""

    __slots__ = (
        "_active_angle",
        "_active_since",
        "_idle_angle",
        "_idle_since",
        "hi",
        "lo",
        "params",
    )

    def __init__(self, params: MonitorParams, lo: float, hi: float) -> None:
        self.params = params
        self.lo = lo
        self.hi = hi
        self.reset()

    def reset(self) -> None:
        """Forget the history (after a restart, or when the leg is re-homed)."""
        self._active_since: float | None = None
        self._active_angle = 0.0
        self._idle_since: float | None = None
        self._idle_angle: float | None = None

    def check(self, now: float, angle: float, commanded: float) -> ErrorCode | None:
        """One observation; returns the code of a symptom that has persisted, or None."""
        p = self.params
        if not self.lo <= angle <= self.hi:
            return ErrorCode.ANG_OUT_OF_RNG
        speed = abs(commanded)
        if speed >= p.command_threshold:
            self._idle_since = None
            if self._active_since is None or abs(angle - self._active_angle) >= p.angle_change:
                self._active_since, self._active_angle = now, angle
            elif now - self._active_since >= p.window:
                return ErrorCode.ANG_NO_CHG
            return None
        self._active_since = None
        if speed >= p.idle_threshold:
            self._idle_since = None  # a small command: neither symptom applies
            return None
        if self._idle_since is None:
            self._idle_since, self._idle_angle = now, None
        elif now - self._idle_since >= p.settle:
            if self._idle_angle is None:
                self._idle_angle = angle
            elif abs(angle - self._idle_angle) >= p.angle_change:
                return ErrorCode.ANG_CHG_NO_CMD
        return None
