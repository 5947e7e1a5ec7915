"""TRIPOD.LIB: the tripod gait, over the master's leg proxies.

Theory of operation
-------------------
Six legs make two tripods, named as the seed's ``tripod_init`` names them, by the side of their
front leg: tripod RIGHT is FRONT RIGHT, MID LEFT and REAR RIGHT; tripod LEFT is FRONT LEFT,
MID RIGHT and REAR LEFT. Each tripod always stands on three feet that enclose the body's centre.

The gait alternates two phases; in each, one tripod pushes (its stance stroke, via 0 -> 1, at
the walking speed) while the other swings (1 -> 2 -> 3 -> 0: lift behind, carry forward, put
down ahead). The table (:data:`TRIPOD_TABLE`)::

    phase   tripod RIGHT              tripod LEFT
    start   -> 0 (touch-down ahead)   -> 1 (lift-off behind)   all six feet on the ground
      0     1           (stance)      2, 3, 0   (swing)
      1     2, 3, 0     (swing)       1         (stance)

Within a tripod the three legs move in step, as the seed does it: ``tripod_move`` sends each leg
the same via point, ``tripod_chk_pos`` polls them until all three report in position, and only
then is the next via point of the tripod's sequence sent. A phase ends when both tripods have
finished their sequences, so the swinging tripod is always down before the other lifts: the two
tripods are never in the air together.

The swing path is twice the stance stroke on the default via points (12 cm against 6), so the
swing speed is the stance speed times their ratio (:class:`~hexotica.control.gait.Paths`), and
both tripods take about the same time; the one that arrives first waits on its feet.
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

STANCE = (LIFT_OFF,)
SWING = (RAISED_BEHIND, RAISED_AHEAD, TOUCH_DOWN)
#: per phase: (tripod RIGHT's via sequence, tripod LEFT's)
TRIPOD_TABLE: tuple[tuple[tuple[int, ...], tuple[int, ...]], ...] = (
    (STANCE, SWING),
    (SWING, STANCE),
)
#: the start-up phase: tripod RIGHT's first via point, tripod LEFT's
TRIPOD_START = (TOUCH_DOWN, LIFT_OFF)


def _other(side: Side) -> Side:
    return Side.LEFT if side is Side.RIGHT else Side.RIGHT


#: the speed (mm/s) of a hurried swing (:meth:`Tripod.hurry`, :meth:`Tripod.restep`), or the
#: gait's own swing speed if faster: the wave's own swing at its default speed runs at 214 mm/s;
#: the steering slows a move whose joints would not follow (ERR_MTR_SPD_LTD)
HURRY_SPEED = 200

#: the stance foot speed (= the body's nominal speed), mm/s, unless told otherwise: the
#: swing at twice that stays under the joints' speed limit
DEFAULT_SPEED = 50.0

class TripodLegs:
    """One tripod (seed ``tripod_struct``): its three legs, the via point they are moving to
    (``position``), the speed, and the via sequence of the current phase (``seq``, ``ndx``)."""

    def __init__(self, side: Side, legs: Sequence[LegTrack]) -> None:
        self.side = side
        self.legs = list(legs)
        self.position: int | None = None
        self.speed = 0
        self.seq: tuple[int, ...] = ()
        self.ndx = 0

    @property
    def names(self) -> list[str]:
        return [t.name for t in self.legs]


class Tripod(GaitBase):
    """The tripod gait (TRIPOD.LIB) over six leg proxies; see the module docstring.

    ``speed`` is the stance foot speed in mm/s, which is the body's nominal speed; the swing
    runs at ``speed`` times the swing/stance path ratio (capped at 255 mm/s). ``paths`` are the
    via points' path lengths (default: the packaged robot's). ``step_timeout`` bounds a phase
    (default: four times its nominal duration, at least 2 s).
    """

    name = "tripod"
    phases_per_cycle = len(TRIPOD_TABLE)

    def __init__(
        self,
        legs: Sequence[LegProxy],
        speed: float = DEFAULT_SPEED,
        *,
        paths: Paths | None = None,
        step_timeout: float | None = None,
    ) -> None:
        super().__init__(legs, speed, paths=paths, step_timeout=step_timeout)
        self.tripods = (self.tripod_init(Side.RIGHT), self.tripod_init(Side.LEFT))
        #: the phase in progress: -1 is the start-up, then indexes into TRIPOD_TABLE
        self.phase: int | None = None
        #: the stance ended early this phase: the swinging tripod goes straight down (skipping
        #: the carry forward to raised ahead), so that the next phase starts sooner
        self._hurry = False
        self._hurried = False
        self._direct = False
        #: the swinging tripod, on its way down, goes back up to land again (:meth:`restep`)
        self._restep = False
        self._restepped = False  # ... and did this phase: a hurry does not cut its way up short
        self._down = False  # ... and comes straight down now (:meth:`come_down`)

    def tune(self, speed: float) -> None:
        """Stance at ``speed`` mm/s, swing at the path ratio times that."""
        self.stance_speed = foot_speed(speed)
        self.speed_ratio = self.paths.swing / self.paths.stance
        self.swing_speed = self.air_speed = foot_speed(speed * self.speed_ratio)
        self.nominal_phase = self.paths.stance / (self.stance_speed / 1000.0)

    def start_positions(self) -> dict[int, int]:
        return {t.index: via for tripod, via in zip(self.tripods, TRIPOD_START, strict=True)
                for t in tripod.legs}

    def started(self) -> None:
        self.phase = -1
        self.begin_phase()
        for tripod, via in zip(self.tripods, TRIPOD_START, strict=True):
            tripod.seq, tripod.ndx = (via,), 0
            tripod.position, tripod.speed = via, self.swing_speed

    def tripod_init(self, side: Side) -> TripodLegs:
        """The tripod named after ``side`` (seed ``tripod_init``): the front and rear legs of
        that side and the middle leg of the other."""
        return TripodLegs(
            side,
            [
                self.track(Module.FRONT, side),
                self.track(Module.MID, _other(side)),
                self.track(Module.REAR, side),
            ],
        )

    async def move(self, tripod: TripodLegs, position: int, speed: int) -> None:
        """Send each leg of ``tripod`` to via point ``position`` (seed ``tripod_move``)."""
        tripod.position, tripod.speed = position, speed
        for track in tripod.legs:
            await self.send(track, position, speed)

    async def chk_pos(self, tripod: TripodLegs) -> bool:
        """Whether all three legs are in position; stops at the first that is not (seed
        ``tripod_chk_pos``)."""
        return await self.group_in_position(tripod.legs)

    async def handler(self) -> None:
        """One step of the gait (seed ``tripod_handler``), called repeatedly by the master's
        main loop: advance each tripod whose legs arrived, start the next phase when both
        are done; raises :class:`~hexotica.control.gait.StepTimeout` if a phase overruns."""
        self.calls += 1
        if self.phase is None:
            self.phase = -1
            self.begin_phase()
            for tripod, via in zip(self.tripods, TRIPOD_START, strict=True):
                tripod.seq, tripod.ndx = (via,), 0
                await self.move(tripod, via, self.swing_speed)
            return
        done = True
        for tripod in self.tripods:
            if self._hurry and not self._hurried and tripod.seq == SWING:
                await self._hurry_swing(tripod)
            if self._restep and tripod.seq == SWING and tripod.position == TOUCH_DOWN:
                # back up to raised ahead (aimed for the new twist), then down again
                self._restep, self._restepped = False, True
                tripod.ndx = SWING.index(RAISED_AHEAD)
                await self.move(tripod, RAISED_AHEAD, max(tripod.speed, HURRY_SPEED))
            elif self._down and tripod.seq == SWING and tripod.position == RAISED_AHEAD:
                self._down = False
                if not all(t.reached for t in tripod.legs):
                    await self.move(tripod, TOUCH_DOWN, tripod.speed)
                    tripod.ndx = len(SWING) - 1
            if not await self.chk_pos(tripod):
                done = False
            elif tripod.ndx + 1 < len(tripod.seq):
                tripod.ndx += 1
                if self._hurry and tripod.seq == SWING and tripod.seq[tripod.ndx] == RAISED_AHEAD:
                    tripod.ndx += 1
                    tripod.speed = max(tripod.speed, HURRY_SPEED)
                await self.move(tripod, tripod.seq[tripod.ndx], tripod.speed)
                done = False
        if not done:
            await self.check_timeout(self.tracks, self.phase)
            return
        if self.phase >= 0:
            self.steps += 1
        self.phase = (self.phase + 1) % len(TRIPOD_TABLE)
        self._hurry = self._hurried = self._restep = self._restepped = self._down = False
        self.begin_phase()
        for tripod, seq in zip(self.tripods, TRIPOD_TABLE[self.phase], strict=True):
            tripod.seq, tripod.ndx = seq, 0
            speed = self.stance_speed if seq == STANCE else self.swing_speed
            await self.move(tripod, seq[0], speed)

    def hurry(self, direct: bool = False) -> None:
        if self.phase is not None and self.phase >= 0:
            self._hurry = True
            self._direct = direct

    def restep(self) -> None:
        if self.phase is not None and self.phase >= 0:
            self._restep = True

    def come_down(self) -> None:
        if self._restepped:
            self._down = True

    async def _hurry_swing(self, tripod: TripodLegs) -> None:
        """Bring the swinging tripod down as soon as it can: at least HURRY_SPEED, and from
        on its way up ahead straight down (unless it is going back up from low, :meth:`restep`:
        that rise is finished first); on its way up, the lift is finished, faster, first,
        unless the steering said it may come straight down (``direct``)."""
        self._hurried = True
        tripod.speed = max(tripod.speed, HURRY_SPEED)
        if (tripod.position == RAISED_AHEAD and not self._restepped) or (
                self._direct and tripod.position == RAISED_BEHIND
                and not all(t.reached for t in tripod.legs)):
            tripod.ndx = len(SWING) - 1
            await self.move(tripod, TOUCH_DOWN, tripod.speed)
        elif tripod.position is not None and not all(t.reached for t in tripod.legs):
            await self.move(tripod, tripod.position, tripod.speed)

    def swinging(self) -> list[TripodLegs]:
        """The tripods whose current sequence is a swing (at most one, by construction)."""
        return [t for t in self.tripods if t.seq == SWING]
