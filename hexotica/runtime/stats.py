"""Timing statistics of a fixed-rate task, cheap enough to stay on at 1 kHz.

Theory of operation
-------------------
The hot path (:meth:`TaskStats.record`, once per tick) does four float stores into preallocated
``array('d')`` rings and two comparisons for the running maxima: no allocation, no sorting, no
numpy call (a numpy scalar store costs ~3x a plain ``array`` store). Percentiles are computed on
demand, with :func:`numpy.percentile` over a zero-copy view of the ring, so they describe the last
``window`` ticks; counters and maxima cover every tick since the last :meth:`TaskStats.reset`.

All times are in seconds. *Lateness* is the loop time at which a step started minus the tick's
deadline; *exec time* is the step's duration on ``time.perf_counter`` (its real cost, which is
what matters on virtual time too, where the loop clock stands still while code runs).
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt

#: default ring size: 10 s of history at 1 kHz, enough for a meaningful p99.9
DEFAULT_WINDOW = 10_000


@dataclass(frozen=True)
class StatsSummary:
    """A snapshot of :class:`TaskStats`; seconds, ``nan`` where there is no sample yet."""

    ticks: int
    missed: int
    overruns: int
    lateness_p50: float
    lateness_p99: float
    lateness_p999: float
    lateness_max: float
    exec_mean: float
    exec_p99: float
    exec_max: float

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)


class TaskStats:
    """Counters and a ring of per-tick samples for one :class:`~hexotica.runtime.FixedRateTask`.

    ``ticks`` counts steps run, ``missed`` ticks skipped without running (overrun policy
    ``SKIP``), ``overruns`` steps that ended after the next tick's deadline.
    """

    __slots__ = (
        "_exec",
        "_late",
        "_window",
        "exec_max",
        "exec_total",
        "lateness_max",
        "missed",
        "overruns",
        "ticks",
    )

    def __init__(self, window: int = DEFAULT_WINDOW) -> None:
        if window < 1:
            raise ValueError(f"window must be at least 1 sample, got {window}")
        self._window = window
        self._late = array("d", bytes(8 * window))
        self._exec = array("d", bytes(8 * window))
        self.reset()

    def reset(self) -> None:
        """Forget every sample and zero the counters (the ring's memory is kept)."""
        self.ticks = 0
        self.missed = 0
        self.overruns = 0
        self.lateness_max = -math.inf
        self.exec_max = -math.inf
        self.exec_total = 0.0

    @property
    def window(self) -> int:
        """How many of the most recent ticks the percentiles describe."""
        return self._window

    def record(self, lateness: float, exec_time: float) -> None:
        """Account one step that started ``lateness`` late and ran ``exec_time`` (hot path)."""
        i = self.ticks % self._window
        self._late[i] = lateness
        self._exec[i] = exec_time
        self.ticks += 1
        self.exec_total += exec_time
        if lateness > self.lateness_max:
            self.lateness_max = lateness
        if exec_time > self.exec_max:
            self.exec_max = exec_time

    def _chronological(self, ring: array[float]) -> npt.NDArray[np.float64]:
        n = min(self.ticks, self._window)
        view = np.frombuffer(ring, dtype=np.float64)
        if self.ticks <= self._window:
            return view[:n].copy()
        i = self.ticks % self._window
        return np.concatenate((view[i:], view[:i]))

    def lateness_samples(self) -> npt.NDArray[np.float64]:
        """The lateness of the last ``min(ticks, window)`` steps, oldest first (a copy)."""
        return self._chronological(self._late)

    def exec_samples(self) -> npt.NDArray[np.float64]:
        """The exec time of the last ``min(ticks, window)`` steps, oldest first (a copy)."""
        return self._chronological(self._exec)

    def lateness(self, q: float) -> float:
        """The ``q``-th percentile (0..100, numpy's linear method) of the windowed lateness."""
        return percentile(self.lateness_samples(), q)

    @property
    def lateness_p50(self) -> float:
        return self.lateness(50)

    @property
    def lateness_p99(self) -> float:
        return self.lateness(99)

    @property
    def lateness_p999(self) -> float:
        return self.lateness(99.9)

    @property
    def exec_mean(self) -> float:
        """Mean exec time over every tick since the last reset."""
        return self.exec_total / self.ticks if self.ticks else math.nan

    @property
    def exec_p99(self) -> float:
        return percentile(self.exec_samples(), 99)

    def summary(self) -> StatsSummary:
        """A consistent snapshot of every figure (one sort per ring)."""
        late = self.lateness_samples()
        p50, p99, p999 = (
            (math.nan,) * 3 if late.size == 0 else np.percentile(late, [50, 99, 99.9]).tolist()
        )
        return StatsSummary(
            ticks=self.ticks,
            missed=self.missed,
            overruns=self.overruns,
            lateness_p50=p50,
            lateness_p99=p99,
            lateness_p999=p999,
            lateness_max=self.lateness_max if self.ticks else math.nan,
            exec_mean=self.exec_mean,
            exec_p99=self.exec_p99,
            exec_max=self.exec_max if self.ticks else math.nan,
        )

    def __repr__(self) -> str:
        if not self.ticks:
            return f"TaskStats(ticks=0, missed={self.missed})"
        s = self.summary()
        return (
            f"TaskStats(ticks={s.ticks}, missed={s.missed}, overruns={s.overruns}, "
            f"lateness p50={s.lateness_p50 * 1e6:.1f}us p99={s.lateness_p99 * 1e6:.1f}us "
            f"max={s.lateness_max * 1e6:.1f}us, exec mean={s.exec_mean * 1e6:.1f}us)"
        )


def percentile(samples: Sequence[float] | npt.NDArray[np.float64], q: float) -> float:
    """The ``q``-th percentile (0..100) of ``samples``, numpy's linear method (linear between
    the closest ranks); nan when there are none. The one percentile of the package: task
    lateness, the bus master's round trips, the soak's distances, the benchmarks'.
    ValueError for a ``q`` outside 0..100."""
    if not 0 <= q <= 100:
        raise ValueError(f"percentile must be within 0..100, got {q}")
    if len(samples) == 0:
        return math.nan
    return float(np.percentile(samples, q))
