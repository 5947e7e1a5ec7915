"""Per-tick samples of the jitter benchmark and the figures drawn from them."""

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
        wake = np.frombuffer(self.wake, dtype=np.float64)[: self.n]
        deadline = np.frombuffer(self.deadline, dtype=np.float64)[: self.n]
        lateness = wake - deadline
        return Result(name, lateness, _drift(deadline, lateness), missed, cpu, note)


#: the drift fit's bins: enough points for a median of slopes, enough ticks per bin to median
DRIFT_BINS = 20


def _drift(deadline: Floats, lateness: Floats) -> float:
    """The run's slip: a robust slope of lateness vs deadline, times the run's length.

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
    slope = float(np.median((y[j] - y[i])[ok] / dx[ok]))
    return slope * float(deadline[-1] - deadline[0])


#: a strategy: (rate_hz, seconds, SCHED_FIFO priority or None) -> its result, None if absent
