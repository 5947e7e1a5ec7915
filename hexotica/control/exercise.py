"""The exercise: every leg through its four via points together, one via point per step.

Not a gait (the body does not walk: all feet lift at once); a bring-up and test routine for a
robot on a stand, whose slaves run elsewhere, driven like a gait by the master's main loop
(``hexotica master --gait exercise``). One call of the handler either commands the next via
point to every leg or checks, with ``leg_info_chk_pos`` (crash recovery included), which legs
have got there; a step is complete when every leg has.

A STOP error reported by a leg is resumed (the next move clears a reported STOP), as in every
gait (:meth:`~hexotica.control.gait.GaitBase.poll`); a FATAL error, a NAK or an unreachable
slave ends the exercise with the leg's :class:`~hexotica.control.leg_info.LegFault`.
"""

from __future__ import annotations

from collections.abc import Sequence

from hexotica.control.gait import GaitBase, LegProxy, Paths, foot_speed

#: via points visited in order (0 touch-down ahead, 1 lift-off behind, 2 raised behind, 3 ahead)
ORDER = (0, 1, 2, 3)
#: the foot speed (mm/s) unless told otherwise
DEFAULT_SPEED = 50.0


class Exercise(GaitBase):
    """Move every leg through the via points in :data:`ORDER`, at ``speed`` mm/s."""

    name = "exercise"
    phases_per_cycle = len(ORDER)

    def __init__(self, legs: Sequence[LegProxy], speed: float = DEFAULT_SPEED, *,
                 paths: Paths | None = None, step_timeout: float | None = None) -> None:
        super().__init__(legs, speed, paths=paths, step_timeout=step_timeout)
        self._k = -1  # index into ORDER of the via point being moved to
        self._moving = False

    def tune(self, speed: float) -> None:
        self.stance_speed = self.air_speed = foot_speed(speed)
        p = self.paths
        self.nominal_phase = max(p.stance, p.lift, p.forward, p.lower) / (speed / 1000.0)

    @property
    def via(self) -> int | None:
        """The via point the legs are moving to (None before the first step)."""
        return None if self._k < 0 else ORDER[self._k % len(ORDER)]

    def start_positions(self) -> dict[int, int]:
        return {t.index: ORDER[0] for t in self.tracks}

    def started(self) -> None:
        self._k, self._moving = 0, False  # every leg stands at ORDER[0]: next, ORDER[1]

    async def handler(self) -> None:
        """One handler call: command the next via point, or check who has got there."""
        self.calls += 1
        if not self._moving:
            self._k += 1
            via = ORDER[self._k % len(ORDER)]
            self.begin_phase()
            for track in self.tracks:
                await self.send(track, via, self.stance_speed)
            self._moving = True
            return
        arrived = [await self.poll(t) for t in self.tracks]
        if all(arrived):
            self.steps += 1
            self._moving = False
        else:
            await self.check_timeout(self.tracks, self._k)
