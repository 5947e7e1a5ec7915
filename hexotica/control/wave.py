"""The wave gait: one leg in the air at a time, front to back, right side then left.

Theory of operation
-------------------
Ours (the 1997 robot had tripod and ripple only). The slowest and most statically stable of the
three: five feet are always on the ground, so the support polygon is never smaller than a
pentagon around the body's centre. The cycle has six phases, one per leg, in :data:`WAVE_ORDER`;
in each, that leg swings (1 -> 2 -> 3 -> 0: lift behind, carry forward, put down ahead) and then
starts its stance stroke (0 -> 1) at once, which lasts the five phases until its next swing::

    phase   swinging          the other five
      0     FRONT RIGHT       push (each a fifth of the way further through its stroke)
      1     MID RIGHT
      2     REAR RIGHT
      3     FRONT LEFT
      4     MID LEFT
      5     REAR LEFT

Speeds: ``speed`` is the stance foot speed; a phase lasts a fifth of a stroke, and the swing is
given the speed that covers its path in one phase (on the default via points: 12 cm in a fifth
of 6 cm's time, ten times the stance speed, capped at 255 mm/s; hence the low default).

Start-up: every leg goes to lift-off (1), so each starts its first stance stroke when it comes
down in turn; the first cycle is a ramp. A swing waits for its leg to report lift-off, as
ripple's *up* does, so a slow stroke holds the wave up rather than being cut short.

Polling: each step asks the swinging leg and, in turn, one of the legs still pushing.
"""

from __future__ import annotations

from collections.abc import Sequence

from hexotica.control.description import Module, Side
from hexotica.control.gait import (
    LIFT_OFF,
    RAISED_AHEAD,
    RAISED_BEHIND,
    TOUCH_DOWN,
    GaitBase,
    LegProxy,
    LegTrack,
    Paths,
    foot_speed,
)

#: the order of the swings, one per phase
WAVE_ORDER: tuple[tuple[Module, Side], ...] = (
    (Module.FRONT, Side.RIGHT),
    (Module.MID, Side.RIGHT),
    (Module.REAR, Side.RIGHT),
    (Module.FRONT, Side.LEFT),
    (Module.MID, Side.LEFT),
    (Module.REAR, Side.LEFT),
)
#: the swing's via points, in order
SWING = (RAISED_BEHIND, RAISED_AHEAD, TOUCH_DOWN)
#: the share of a phase the swing is given: the rest is slack for what the nominal timing does
#: not see (the leg's acceleration, settling into position, the polling), so that the pushing
#: legs do not finish their strokes early and stand, bunched behind, while the swing ends
SWING_SHARE = 0.7
#: the stance foot speed (mm/s) unless told otherwise: the swing at 2 / (SWING_SHARE / 5) =
#: about 14 times that stays under the wire's 255 mm/s
DEFAULT_SPEED = 15.0


class Wave(GaitBase):
    """The wave gait over six leg proxies; see the module docstring.

    ``speed`` is the stance foot speed in mm/s; ``paths`` the via points' path lengths;
    ``step_timeout`` bounds a phase (default: eight times its nominal duration, at least 2 s).
    """

    name = "wave"
    phases_per_cycle = len(WAVE_ORDER)
    timeout_phases = 8.0  # a swing waits for its leg's stance stroke to end

    def __init__(
        self,
        legs: Sequence[LegProxy],
        speed: float = DEFAULT_SPEED,
        *,
        paths: Paths | None = None,
        step_timeout: float | None = None,
        order: Sequence[tuple[Module, Side]] = WAVE_ORDER,
    ) -> None:
        """``order`` is the order of the swings; a leg missing from it is out of service
        (lifted, left alone: :func:`~hexotica.control.stability.wave_order` picks an order for
        five legs that keeps the body stable)."""
        if len(order) < 3 or len(set(order)) != len(order):
            raise ValueError(f"a wave needs at least three distinct legs, got {order}")
        self._legs_walking = len(order)
        super().__init__(legs, speed, paths=paths, step_timeout=step_timeout)
        self.order = [self.track(m, s) for m, s in order]
        for t in self.tracks:
            t.enabled = t in self.order
        self.phases_per_cycle = len(self.order)
        if len(self.order) < len(self.tracks):
            self.name = f"wave ({len(self.order)} legs)"
        #: the phase in progress: -1 is the start-up, then indexes into WAVE_ORDER
        self.phase: int | None = None
        self._ndx = -1  # index into SWING of the swinging leg's move; -1: waiting to lift
        self._turn = 0

    def tune(self, speed: float) -> None:
        """Stance at ``speed`` mm/s, the swing in a share of one phase."""
        p = self.paths
        self.stance_speed = foot_speed(speed)
        phase = p.stance / (self._legs_walking - 1) / (self.stance_speed / 1000.0)
        self.nominal_phase = phase
        self.swing_speed = self.air_speed = foot_speed(p.swing / (SWING_SHARE * phase) * 1000.0)
        self.speed_ratio = (self._legs_walking - 1) * p.swing / (SWING_SHARE * p.stance)

    def start_positions(self) -> dict[int, int]:
        return {t.index: LIFT_OFF for t in self.order}

    def started(self) -> None:
        self.phase = -1
        self.begin_phase()

    @property
    def swinging(self) -> LegTrack | None:
        """The leg whose swing this phase is (None during the start-up)."""
        return None if self.phase is None or self.phase < 0 else self.order[self.phase]

    async def handler(self) -> None:
        """One step of the gait; raises :class:`~hexotica.control.gait.StepTimeout` if a phase
        overruns."""
        self.calls += 1
        if self.phase is None:
            self.phase = -1
            self.begin_phase()
            for t in self.order:
                await self.send(t, LIFT_OFF, self.swing_speed)
            return
        if self.phase == -1:
            if await self.group_in_position(self.order):
                self._next_phase()
            else:
                await self.check_timeout(self.order, -1)
            return
        track = self.order[self.phase]
        done = False
        if await self.poll(track):
            if self._ndx + 1 < len(SWING):
                self._ndx += 1
                await self.send(track, SWING[self._ndx], self.swing_speed)
            else:  # down: push at once
                await self.send(track, LIFT_OFF, self.stance_speed)
                done = True
        pushing = [t for t in self.order if t is not track and not t.reached]
        if pushing:
            self._turn = (self._turn + 1) % len(pushing)
            await self.poll(pushing[self._turn])
        if done:
            self.steps += 1
            self._next_phase()
        else:
            await self.check_timeout([track], self.phase)

    def _next_phase(self) -> None:
        assert self.phase is not None
        self.phase = (self.phase + 1) % len(self.order)
        self._ndx = -1
        self.begin_phase()
