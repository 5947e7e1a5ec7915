"""The jitter benchmark's schedule: every strategy in short slices, round-robin, shuffled.

Theory of operation
-------------------
This VM stalls the process for up to 100+ ms at random moments. Run strategy after strategy,
S seconds each, and each meets different stalls: the within-run comparison of their tails is
decided by which one the stalls happened to hit. Interleaved, they share them: the run is cut
into rounds, and in each round every strategy runs one slice (``--slice`` seconds, about), in
an order shuffled per round by a seeded RNG, so that no strategy always follows the same one
(the one before may leave the caches, the CPU frequency or the scheduler in some state).

Each strategy gets its whole ``--seconds``: its ``round(rate * seconds)`` ticks are split
over the rounds as evenly as integers allow (slices differ by at most one tick), so the
pooled run has exactly as many ticks as one continuous run of ``--seconds`` would.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

#: the schedule's RNG seed: the same order on every run, so runs differ only by the machine
SEED = 0
#: ticks per slice, at least: a Theil-Sen drift of fewer points is no fit
MIN_SLICE_TICKS = 2


@dataclass(frozen=True)
class Slot:
    """One slice of the schedule: in round ``round``, strategy number ``strategy``, ``ticks``."""

    round: int
    strategy: int
    ticks: int


def rounds_for(rate: float, seconds: float, slice_s: float) -> int:
    """How many rounds (slices per strategy) ``seconds`` at ``rate`` make in ``slice_s`` slices.

    ``seconds / slice_s`` rounded up (a float quotient a hair above a whole number, such as
    3 / 0.3, is not rounded up to one more), and never so many that a slice has fewer than
    :data:`MIN_SLICE_TICKS` ticks.
    """
    total = max(MIN_SLICE_TICKS, round(rate * seconds))
    wanted = max(1, math.ceil(seconds / slice_s - 1e-9))
    return max(1, min(wanted, total // MIN_SLICE_TICKS))


def schedule(
    strategies: int, rate: float, seconds: float, slice_s: float, seed: int = SEED
) -> list[Slot]:
    """The slots to run, in order: ``rounds_for(...)`` rounds, each strategy once per round."""
    total = max(MIN_SLICE_TICKS, round(rate * seconds))
    rounds = rounds_for(rate, seconds, slice_s)
    base, extra = divmod(total, rounds)
    rng = random.Random(seed)
    slots: list[Slot] = []
    for r in range(rounds):
        order = list(range(strategies))
        rng.shuffle(order)
        ticks = base + (1 if r < extra else 0)
        slots.extend(Slot(r, i, ticks) for i in order)
    return slots
