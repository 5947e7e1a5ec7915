"""The exercise: every leg through its four via points together, one via point per step.

Not a gait (the body does not walk: all feet lift at once); a bring-up and test routine for a
robot whose slaves run elsewhere, driven like a gait by the master's main loop, over
:class:`~hexotica.control.leg_info.LegInfo` objects only. One call of :meth:`Exercise.step`
is one handler call (the seed's ``tripod_handler`` shape): it either commands the next via
point to every leg or checks, with ``leg_info_chk_pos`` (crash recovery included), which legs
have got there. A step is complete when every leg has.

A STOP error reported by a leg is resumed (``LegInfo.resume``: the next move clears a
reported STOP) up to ``max_resumes`` times per leg over the run; a FATAL error, a NAK or an
unreachable slave ends the exercise with the leg's :class:`LegFault`.
"""

from __future__ import annotations

from collections.abc import Iterable

from hexotica.control.leg_info import LegErrorLatched, LegFault, LegInfo
from hexotica.proto import Severity

#: via points visited in order (0 touch-down ahead, 1 lift-off behind, 2 raised behind, 3 ahead)
ORDER = (0, 1, 2, 3)


class Exercise:
    """Move every leg through the via points in :data:`ORDER`, at ``speed`` mm/s."""

    name = "exercise"

    def __init__(self, legs: Iterable[LegInfo], speed: int, *, max_resumes: int = 3) -> None:
        self.legs = list(legs)
        self.speed = speed
        self.max_resumes = max_resumes
        #: via points every leg has reached
        self.steps = 0
        self.resumed = 0
        self._k = -1  # index into ORDER of the via point being moved to
        self._waiting: list[LegInfo] = []
        self._resumes: dict[int, int] = {}

    @property
    def via(self) -> int | None:
        """The via point the legs are moving to (None before the first step)."""
        return None if self._k < 0 else ORDER[self._k % len(ORDER)]

    async def step(self) -> int:
        """One handler call; returns the steps completed so far. Raises :class:`LegFault`."""
        if not self._waiting:
            self._k += 1
            via = ORDER[self._k % len(ORDER)]
            for leg in self.legs:
                await leg.move(via, self.speed)
            self._waiting = list(self.legs)
            return self.steps
        still: list[LegInfo] = []
        for leg in self._waiting:
            try:
                if not await leg.in_position():
                    still.append(leg)
            except LegErrorLatched as exc:
                used = self._resumes.get(id(leg), 0)
                if exc.severity != Severity.STOP or used >= self.max_resumes:
                    raise
                self._resumes[id(leg)] = used + 1
                self.resumed += 1
                await leg.resume()
                still.append(leg)
        self._waiting = still
        if not still:
            self.steps += 1
        return self.steps

    async def stop(self) -> None:
        """Stop every leg, acknowledged (a failure is for the caller to report)."""
        for leg in self.legs:
            await leg.stop()
        self._waiting = []


__all__ = ["ORDER", "Exercise", "LegFault"]
