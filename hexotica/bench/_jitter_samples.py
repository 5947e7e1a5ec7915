"""Per-tick samples of the jitter benchmark, its slices, and the figures pooled from them.

A strategy runs in several short slices (see :mod:`hexotica.bench._jitter_schedule`); each
slice is a :class:`Slice`, and :func:`pool` makes the strategy's one :class:`Result` of them:
lateness percentiles over all slices' ticks together, missed ticks summed, CPU = the slices'
CPU seconds / their wall seconds, and drift = the median of the slices' Theil-Sen slopes times
the deadline span of all slices (the run's length). Not the slope of the pooled samples: every
slice starts on its own schedule, so a loop that slips restarts from zero in each slice and the
pooled points form a saw-tooth whose overall slope says nothing.
"""

from __future__ import annotations

import itertools
from array import array
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from hexotica.errors import HexoticaError

Floats = npt.NDArray[np.float64]


class BenchError(HexoticaError):
    """The benchmark could not run (a peer failed, an output could not be written)."""


@dataclass
class Result:
    name: str
    lateness: Floats  # seconds, one per tick
    drift: float | None  # seconds
    missed: int | None
    cpu: float  # fraction of one core
    note: str = ""

    def as_dict(self) -> dict[str, Any]:
        p50, p99, p999 = np.percentile(self.lateness, [50, 99, 99.9]).tolist()
        return {
            "name": self.name,
            "p50_us": round(p50 * 1e6, 2),
            "p99_us": round(p99 * 1e6, 2),
            "p999_us": round(p999 * 1e6, 2),
            "max_us": round(float(self.lateness.max()) * 1e6, 2),
            "drift_us": None if self.drift is None else round(self.drift * 1e6, 2),
            "missed": self.missed,
            "cpu_pct": round(self.cpu * 100, 1),
            "ticks": int(self.lateness.size),
            "early_pct": round(float(np.mean(self.lateness < 0)) * 100, 2),
            "note": self.note,
        }


class Recorder:
    """Wake times and deadlines in preallocated arrays (the hot path appends two floats)."""

    def __init__(self, n: int) -> None:
        self.wake = array("d", bytes(8 * n))
        self.deadline = array("d", bytes(8 * n))
        self.n = 0

    def add(self, wake: float, deadline: float) -> None:
        self.wake[self.n] = wake
        self.deadline[self.n] = deadline
        self.n += 1

    def result(self, name: str, cpu: float, missed: int | None, note: str = "") -> Result:
        """These ticks as a whole run of their own (drift over their span)."""
        wake = np.frombuffer(self.wake, dtype=np.float64)[: self.n]
        deadline = np.frombuffer(self.deadline, dtype=np.float64)[: self.n]
        lateness = wake - deadline
        return Result(name, lateness, _drift(deadline, lateness), missed, cpu, note)

    def slice(self, cpu_s: float, wall_s: float, missed: int | None) -> Slice:
        """These ticks as one slice of a run (its lateness is a new array, not a view)."""
        wake = np.frombuffer(self.wake, dtype=np.float64)[: self.n]
        deadline = np.frombuffer(self.deadline, dtype=np.float64)[: self.n]
        lateness = wake - deadline
        span = float(deadline[-1] - deadline[0]) if self.n >= 2 else 0.0
        return Slice(lateness, _slope(deadline, lateness), span, missed, cpu_s, wall_s)


@dataclass
class Slice:
    """One slice of a strategy's run: its ticks' lateness, and what pooling needs besides."""

    lateness: Floats  # seconds, one per tick
    slope: float | None  # lateness trend within the slice, s per s; None: not fitted
    span: float  # seconds from the slice's first deadline to its last
    missed: int | None
    cpu_s: float  # process (or child) CPU seconds during the slice
    wall_s: float
    spin_s: float = 0.0  # of which spent spinning in a hybrid wait
    margin: float | None = None  # the hybrid wait's margin at the slice's end


def pool(name: str, slices: list[Slice], note: str = "") -> Result:
    """A strategy's result from all its slices (the module docstring says how)."""
    if not slices:
        raise ValueError("pool() needs at least one slice")
    lateness = np.concatenate([s.lateness for s in slices])
    slopes = [s.slope for s in slices if s.slope is not None]
    span = sum(s.span for s in slices)
    drift = float(np.median(slopes)) * span if slopes else None
    counts = [s.missed for s in slices]
    missed = None if None in counts else sum(c for c in counts if c is not None)
    wall = sum(s.wall_s for s in slices)
    cpu = sum(s.cpu_s for s in slices) / wall if wall > 0 else 0.0
    parts = [note] if note else []
    margin = slices[-1].margin
    if margin is not None:
        spin = sum(s.spin_s for s in slices) / wall if wall > 0 else 0.0
        parts.append(f"margin {margin * 1e6:.0f}us spin {spin:.0%}")
    return Result(name, lateness, drift, missed, cpu, "; ".join(parts))


#: the drift fit's bins: enough points for a median of slopes, enough ticks per bin to median
DRIFT_BINS = 20


def _drift(deadline: Floats, lateness: Floats) -> float:
    """The run's slip: :func:`_slope` times the run's length."""
    if lateness.size < 2:
        return 0.0
    return _slope(deadline, lateness) * float(deadline[-1] - deadline[0])


def _slope(deadline: Floats, lateness: Floats) -> float:
    """A robust slope of lateness vs deadline (seconds of lateness per second of schedule).

    Ticks are cut into :data:`DRIFT_BINS` bins in order; each bin is reduced to its median
    deadline and median lateness, and the slope is the Theil-Sen estimate over those points
    (the median of the slopes of every pair). A stall, early or late, moves at most a few
    bins' medians, and the median of the pairwise slopes ignores them: only a trend shared by
    the whole run counts. (Comparing the first and last tenth alone was fooled by one stall.)
    """
    n = lateness.size
    if n < 2:
        return 0.0
    bins = min(DRIFT_BINS, n)
    edges = np.linspace(0, n, bins + 1).astype(int)
    cuts = list(itertools.pairwise(edges.tolist()))
    x = np.array([np.median(deadline[a:b]) for a, b in cuts])
    y = np.array([np.median(lateness[a:b]) for a, b in cuts])
    i, j = np.triu_indices(bins, k=1)
    dx = x[j] - x[i]
    ok = dx > 0
    if not ok.any():
        return 0.0
    return float(np.median((y[j] - y[i])[ok] / dx[ok]))
