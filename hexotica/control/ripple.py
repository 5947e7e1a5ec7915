"""RIPPLE.LIB: the ripple gait, over the master's leg proxies.

Theory of operation
-------------------
On each side one leg at a time *ripples* (swings) while the other two push; the swings run
from the rear to the front (REAR, MID, FRONT, REAR, ...), and the two sides are half a cycle
apart, so a swing starts on one side when the other side's swing is half done. Each leg is on
the ground two thirds of the time and at most two legs (one per side) are ever in the air.

The cycle has six phases of half a swing each. The rippling leg's sequence (seed
``ripple_struct.seq``) is split at its top: *up* is 1 -> 2 -> 3 (lift behind, carry forward),
*down* is 3 -> 0 (put down ahead). A leg that is down starts its stance stroke 0 -> 1 at once,
at the walking speed, which takes the four phases until its next swing; the next *up* waits
until the leg has reported lift-off position 1. The table (:data:`RIPPLE_TABLE`)::

    phase   right side         left side
      0     REAR  up           MID   down
      1     REAR  down         FRONT up
      2     MID   up           FRONT down
      3     MID   down         REAR  up
      4     FRONT up           REAR  down
      5     FRONT down         MID   up

A phase ends when both sides' rippling legs reported the end of their half (3 after up, 0 after
down); the stance strokes run across phases and hold a phase up only through the next *up*.

Start-up (:data:`RIPPLE_START`) puts every leg where the table's phase 0 expects it: the legs
whose stance is mostly done at 1, FRONT RIGHT (a quarter through its stance) at 0 and pushing,
MID LEFT (about to come down) raised ahead at 3.

Speeds: ``speed`` is the stance foot speed (the body's nominal speed); a phase lasts a quarter of
a stroke, and each half swing is given the speed that covers its path in one phase (on the
default via points: up 9 cm at 6x, down 3 cm at 2x the stance speed; capped at 255 mm/s).

Polling: each step asks each side's rippling leg (seed ``ripple_chk_pos``) and, in turn, one of
the side's other travelling legs, so a side costs at most two polls per step.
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

UP = (RAISED_BEHIND, RAISED_AHEAD)
DOWN = (TOUCH_DOWN,)
#: per phase: ((right side's rippling leg, its half), (left side's, its half))
RIPPLE_TABLE: tuple[tuple[tuple[Module, tuple[int, ...]], tuple[Module, tuple[int, ...]]], ...] = (
    ((Module.REAR, UP), (Module.MID, DOWN)),
    ((Module.REAR, DOWN), (Module.FRONT, UP)),
    ((Module.MID, UP), (Module.FRONT, DOWN)),
    ((Module.MID, DOWN), (Module.REAR, UP)),
    ((Module.FRONT, UP), (Module.REAR, DOWN)),
    ((Module.FRONT, DOWN), (Module.MID, UP)),
)
#: start-up: each leg's first via point, (module, side) -> via
RIPPLE_START: dict[tuple[Module, Side], int] = {
    (Module.REAR, Side.RIGHT): LIFT_OFF,
    (Module.MID, Side.RIGHT): LIFT_OFF,
    (Module.FRONT, Side.RIGHT): TOUCH_DOWN,
    (Module.REAR, Side.LEFT): LIFT_OFF,
    (Module.MID, Side.LEFT): RAISED_AHEAD,
    (Module.FRONT, Side.LEFT): LIFT_OFF,
}
#: the rear-to-front order of a side's swings
ORDER = (Module.REAR, Module.MID, Module.FRONT)


#: the stance foot speed (= the body's nominal speed), mm/s, unless told otherwise: the
#: its lift at six times that stays under the joints' speed limit
DEFAULT_SPEED = 25.0

class RippleSide:
    """One side of the ripple (seed ``ripple_struct``): its three legs rear to front, the
    rippling leg, the via point and speed it is moving to, and its sequence (``seq``,
    ``via_ndx``) for the current half swing."""

    def __init__(self, side: Side, legs: Sequence[LegTrack]) -> None:
        self.side = side
        self.legs = list(legs)
        self.rippling: LegTrack | None = None
        self.position: int | None = None
        self.speed = 0
        self.seq: tuple[int, ...] = ()
        self.via_ndx = 0
        self._turn = 0  # round robin over the pushing legs

    def pushing(self) -> list[LegTrack]:
        """The side's other legs that are still travelling (their stance stroke)."""
        return [t for t in self.legs if t is not self.rippling and not t.reached]

    def raised(self) -> bool:
        """The up half of the swing is done: the rippling leg reported the top (raised
        ahead), and is still in the air."""
        t = self.rippling
        return t is not None and self.seq == UP and self.position == UP[-1] and t.reached

    def next_pushing(self) -> LegTrack | None:
        legs = self.pushing()
        if not legs:
            return None
        self._turn = (self._turn + 1) % len(legs)
        return legs[self._turn]


class Ripple(GaitBase):
    """The ripple gait (RIPPLE.LIB) over six leg proxies; see the module docstring.

    ``speed`` is the stance foot speed in mm/s; ``paths`` the via points' path lengths
    (default: the packaged robot's); ``step_timeout`` bounds a phase (default: eight times its
    nominal duration, at least 2 s: an *up* may have to wait for the end of a stance stroke).
    """

    name = "ripple"
    phases_per_cycle = len(RIPPLE_TABLE)
    timeout_phases = 8.0  # an up may have to wait for the end of a stance stroke

    def __init__(
        self,
        legs: Sequence[LegProxy],
        speed: float = DEFAULT_SPEED,
        *,
        paths: Paths | None = None,
        step_timeout: float | None = None,
    ) -> None:
        super().__init__(legs, speed, paths=paths, step_timeout=step_timeout)
        self.sides = (self.ripple_init(Side.RIGHT), self.ripple_init(Side.LEFT))
        #: the phase in progress: -1 is the start-up, then indexes into RIPPLE_TABLE
        self.phase: int | None = None

    def tune(self, speed: float) -> None:
        """Stance at ``speed`` mm/s and each half swing at the speed that covers its path in
        one phase."""
        p = self.paths
        self.stance_speed = foot_speed(speed)
        phase = p.stance / 4 / (self.stance_speed / 1000.0)  # nominal seconds per phase
        self.nominal_phase = phase
        self.up_speed = self.air_speed = foot_speed((p.lift + p.forward) / phase * 1000.0)
        self.speed_ratio = 4.0 * max(p.lift + p.forward, p.lower) / p.stance
        self.down_speed = foot_speed(p.lower / phase * 1000.0)

    def start_positions(self) -> dict[int, int]:
        return {t.index: RIPPLE_START[(t.leg.module, t.leg.side)] for t in self.tracks}

    def started(self) -> None:
        self.phase = -1
        self.begin_phase()

    def ripple_init(self, side: Side) -> RippleSide:
        """One side's ripple structure (seed ``ripple_init``): its legs rear to front."""
        return RippleSide(side, [self.track(m, side) for m in ORDER])

    async def move(self, ripple: RippleSide, position: int, speed: int) -> None:
        """Send the side's rippling leg to ``position`` (seed ``ripple_move``)."""
        assert ripple.rippling is not None
        ripple.position, ripple.speed = position, speed
        await self.send(ripple.rippling, position, speed)

    async def chk_pos(self, ripple: RippleSide) -> bool:
        """Whether the side's rippling leg is back on the ground (seed ``ripple_chk_pos``:
        True once the leg has moved through the via points to arrive in contact with the
        ground). Each via point of ``seq`` is sent once the one before is reported; the up half
        first waits for the leg's stance stroke to end at 1, and ends raised ahead, in the air:
        False (:meth:`RippleSide.raised` says the half is done; the next phase puts it down)."""
        track = ripple.rippling
        if track is None:
            return True
        if not await self.poll(track):
            return False
        if ripple.position is None:  # its stance stroke just ended: lift
            await self.move(ripple, ripple.seq[0], ripple.speed)
            return False
        if ripple.via_ndx + 1 < len(ripple.seq):
            ripple.via_ndx += 1
            await self.move(ripple, ripple.seq[ripple.via_ndx], ripple.speed)
            return False
        if ripple.seq != DOWN:
            return False  # raised ahead: still in the air
        await self.send(track, LIFT_OFF, self.stance_speed)  # down: start pushing at once
        ripple.rippling = None
        return True

    async def handler(self) -> None:
        """One step of the gait (seed ``ripple_handler``), called repeatedly by the master's
        main loop; raises :class:`~hexotica.control.gait.StepTimeout` if a phase overruns."""
        self.calls += 1
        if self.phase is None:
            await self._start_up()
            return
        done = True
        for ripple in self.sides:
            if not (await self.chk_pos(ripple) or ripple.raised()):
                done = False
            other = ripple.next_pushing()
            if other is not None:
                await self.poll(other)
        if self.phase == -1:
            done = all(t.reported is not None for t in self.tracks)
            for t in self.tracks:
                if t.reported == TOUCH_DOWN and t.via == TOUCH_DOWN:
                    await self.send(t, LIFT_OFF, self.stance_speed)
        if not done:
            await self.check_timeout(self._waiting(), self.phase)
            return
        if self.phase >= 0:
            self.steps += 1
        self.phase = (self.phase + 1) % len(RIPPLE_TABLE)
        self.begin_phase()
        for ripple, (module, half) in zip(self.sides, RIPPLE_TABLE[self.phase], strict=True):
            track = self.track(module, ripple.side)
            ripple.rippling, ripple.seq, ripple.via_ndx = track, half, 0
            speed = self.up_speed if half == UP else self.down_speed
            if half == UP and not (track.reached and track.reported == LIFT_OFF):
                ripple.position, ripple.speed = None, speed  # lift once its stroke ends
            else:
                await self.move(ripple, half[0], speed)

    async def _start_up(self) -> None:
        self.phase = -1
        self.begin_phase()
        for t in self.tracks:
            via = RIPPLE_START[(t.leg.module, t.leg.side)]
            await self.send(t, via, self.up_speed if via == RAISED_AHEAD else self.down_speed)

    def _waiting(self) -> list[LegTrack]:
        if self.phase == -1:
            return self.tracks
        return [r.rippling for r in self.sides if r.rippling is not None]

    def in_the_air(self) -> list[LegTrack]:
        """Legs sent above the ground (2 or 3) or coming down from it and not yet down."""
        return [
            t
            for t in self.tracks
            if t.via in UP or (t.via == TOUCH_DOWN and not t.reached and t.reported in UP)
        ]
