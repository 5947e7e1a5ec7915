"""The one registry of gaits: names, classes and default speeds, for the Robot and the commands.

Every gait here is a :class:`~hexotica.control.gait.GaitBase` (the
:class:`~hexotica.control.gait.Gait` protocol): built over six leg proxies at a stance speed
with the via points' path lengths, driven by ``await gait.step()``, switchable while walking.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from hexotica.control import exercise, ripple, tripod, wave
from hexotica.control.gait import GaitBase, LegProxy, Paths


@dataclass(frozen=True)
class GaitSpec:
    """A gait: its class, the stance speed (mm/s) it walks at unless told, one line on it."""

    name: str
    cls: type[tripod.Tripod] | type[ripple.Ripple] | type[wave.Wave] | type[exercise.Exercise]
    default_speed: float
    summary: str
    #: False for a routine that is not a walk (every foot lifts at once: a robot on a stand)
    walks: bool = True


GAITS: dict[str, GaitSpec] = {
    spec.name: spec
    for spec in (
        GaitSpec("tripod", tripod.Tripod, tripod.DEFAULT_SPEED,
                 "two tripods alternate; the fastest (TRIPOD.LIB)"),
        GaitSpec("ripple", ripple.Ripple, ripple.DEFAULT_SPEED,
                 "one leg per side swings, rear to front (RIPPLE.LIB)"),
        GaitSpec("wave", wave.Wave, wave.DEFAULT_SPEED,
                 "one leg at a time, front to back; the slowest and most stable"),
        GaitSpec("exercise", exercise.Exercise, exercise.DEFAULT_SPEED,
                 "every leg through its via points together: a bring-up routine, not a walk",
                 walks=False),
    )
}
#: the gaits that walk (what a walking robot may change to)
WALKING_GAITS = tuple(name for name, spec in GAITS.items() if spec.walks)


def gait_spec(name: str) -> GaitSpec:
    """The gait called ``name``; ValueError naming the known ones otherwise."""
    try:
        return GAITS[name]
    except KeyError:
        raise ValueError(f"unknown gait {name!r}; one of {', '.join(GAITS)}") from None


def make_gait(name: str, legs: Sequence[LegProxy], speed: float | None = None, *,
              paths: Paths | None = None) -> GaitBase:
    """A new gait ``name`` over ``legs`` at stance ``speed`` mm/s (default: the gait's)."""
    spec = gait_spec(name)
    return spec.cls(legs, spec.default_speed if speed is None else speed, paths=paths)
