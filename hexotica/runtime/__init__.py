"""The event-loop side of Hexotica: fixed-rate tasks, precise and virtual time, timing statistics.

One asyncio loop runs every periodic job of a node (the seed's ``leg_handler`` interrupts, the
master's gait handlers) as a :class:`FixedRateTask`, on absolute deadlines from the running loop's
clock. Nothing here owns a loop unless asked: a task runs inside whatever loop a host application
already runs. For precision, run on :func:`precise_loop_factory`'s loop (microsecond timeouts plus
a :class:`HybridWait`); for simulation and tests, on :func:`virtual_loop_factory`'s (time jumps to
the next timer, deterministic). See docs/runtime.md.
"""

from hexotica.runtime.precise import HybridWait, PreciseEventLoop, precise_loop_factory, run_precise
from hexotica.runtime.stats import StatsSummary, TaskStats
from hexotica.runtime.task import FixedRateTask, Overrun, TaskState
from hexotica.runtime.ticks import TickTimer, VirtualClock, virtual_clock_of
from hexotica.runtime.virtual import (
    VirtualEventLoop,
    VirtualSelector,
    run_virtual,
    virtual_loop_factory,
)

__all__ = [
    "FixedRateTask",
    "HybridWait",
    "Overrun",
    "PreciseEventLoop",
    "StatsSummary",
    "TaskState",
    "TaskStats",
    "TickTimer",
    "VirtualClock",
    "VirtualEventLoop",
    "VirtualSelector",
    "precise_loop_factory",
    "run_precise",
    "run_virtual",
    "virtual_clock_of",
    "virtual_loop_factory",
]
