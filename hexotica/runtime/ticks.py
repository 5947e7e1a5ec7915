"""The virtual clock and the tick heap of :class:`~hexotica.runtime.VirtualEventLoop`.

Theory of operation
-------------------
These are the parts of the virtual loop that run thousands of times per simulated second, kept
apart from the asyncio subclass so that they can be compiled (setup.py, ``HEXOTICA_MYPYC``):

- :class:`VirtualClock` holds the loop's time; its :meth:`~VirtualClock.read` *is* the loop's
  ``time()``, so a joint or a leg reading the clock calls it directly.
- :class:`TickHeap` is the heap of periodic ticks: one :class:`TickTimer` per periodic job,
  re-armed for each tick with an entry ``(when, -rate_hz, serial, generation, timer)``. The
  tuple order *is* the tie order documented in :mod:`hexotica.runtime.virtual`: at one instant
  faster rates first, then older timers first. Cancelling or re-arming bumps the timer's
  generation, and a popped entry of another generation is skipped (lazy deletion).
- :meth:`TickHeap.run` runs the ticks due up to a limit, back to back, and stops as soon as
  one of them made the loop's ready queue non-empty or armed an asyncio timer earlier than the
  next tick: the selector calls it when the loop would otherwise wait.
"""

from __future__ import annotations

import contextvars
import heapq
import math
from collections.abc import Callable
from typing import Any, final


@final
class VirtualClock:
    """The virtual clock shared by a loop and its selector."""

    __slots__ = ("jumps", "now")

    def __init__(self, start: float) -> None:
        self.now = start
        #: how many times the clock advanced (one per timer-wait that found nothing ready)
        self.jumps = 0

    def read(self) -> float:
        """The clock's reading (the loop's ``time()``)."""
        return self.now


def virtual_clock_of(clock: Callable[[], float]) -> VirtualClock | None:
    """The :class:`VirtualClock` whose reader ``clock`` is (a virtual loop's ``time``), or None.

    A hot reader may keep it and read :attr:`VirtualClock.now` instead of calling ``clock``:
    the same number, without a call.
    """
    owner = getattr(clock, "__self__", None)
    return owner if isinstance(owner, VirtualClock) else None


#: one entry of the tick heap: (when, -rate, timer serial, arm generation, timer)
TickEntry = tuple[float, float, int, int, "TickTimer"]


@final
class TickTimer:
    """A re-armable timer for one periodic callback on a :class:`TickHeap`.

    :meth:`arm` schedules one call of ``callback`` at loop time ``when`` (replacing any call
    armed before); :meth:`cancel` drops the armed call. A call runs in the :mod:`contextvars`
    context the timer was made in.
    """

    __slots__ = ("_callback", "_context", "_gen", "_heap", "_key", "_serial", "armed", "when")

    def __init__(self, heap: list[TickEntry], serial: int, callback: Callable[[], object],
                 rate_hz: float) -> None:
        self._heap = heap
        self._callback = callback
        self._context = contextvars.copy_context()
        self._key = -rate_hz
        self._serial = serial
        self._gen = 0
        self.armed = False
        self.when = math.nan

    def arm(self, when: float) -> None:
        self._gen += 1
        self.armed = True
        self.when = when
        heapq.heappush(self._heap, (when, self._key, self._serial, self._gen, self))

    def cancel(self) -> None:
        if self.armed:
            self.armed = False
            self._gen += 1  # the entry left in the heap is now stale and is skipped

    def fire(self, loop: Any) -> None:
        """Run the callback once; an exception goes to ``loop``'s exception handler."""
        self.armed = False
        try:
            self._context.run(self._callback)
        except (SystemExit, KeyboardInterrupt):
            raise
        except BaseException as exc:
            loop.call_exception_handler({
                "message": f"Exception in tick callback {self._callback!r}",
                "exception": exc,
            })


@final
class TickHeap:
    """The periodic ticks of one loop (see the module docstring)."""

    __slots__ = ("_serial", "entries", "ticks_run")

    def __init__(self) -> None:
        self.entries: list[TickEntry] = []
        self._serial = 0
        #: ticks run so far
        self.ticks_run = 0

    def timer(self, callback: Callable[[], object], rate_hz: float) -> TickTimer:
        self._serial += 1
        return TickTimer(self.entries, self._serial, callback, rate_hz)

    def run(self, loop: Any, clock: VirtualClock, limit: float) -> bool:
        """Run the ticks due no later than ``limit`` and no later than the loop's earliest
        asyncio timer, in heap order, setting ``clock`` to each; stop early once the loop has
        callbacks ready (or is stopping). Returns whether any tick ran.

        ``loop`` is the asyncio loop whose ``_scheduled`` heap, ``_ready`` queue and
        ``_stopping`` flag are consulted (a :class:`~hexotica.runtime.VirtualEventLoop`).
        """
        entries = self.entries
        ran = 0
        while entries:
            scheduled = loop._scheduled
            if scheduled:
                first: float = scheduled[0].when()
                if first < limit:
                    limit = first
            entry = entries[0]
            when = entry[0]
            if when > limit:
                break
            heapq.heappop(entries)
            timer = entry[4]
            if entry[3] != timer._gen:
                continue  # cancelled or re-armed since
            if when > clock.now:
                clock.now = when
                clock.jumps += 1
            ran += 1
            timer.fire(loop)
            if loop._ready or loop._stopping:
                break
        self.ticks_run += ran
        return ran > 0
