"""The virtual clock and the tick heap of :class:`~hexotica.runtime.VirtualEventLoop`.

Theory of operation
-------------------
These are the parts of the virtual loop that run thousands of times per simulated second, kept
apart from the asyncio subclass so that they can be compiled (setup.py, ``HEXOTICA_MYPYC``):

- :class:`VirtualClock` (:mod:`hexotica.virtual_clock`, a leaf every layer may name) holds the
  loop's time; its :meth:`~VirtualClock.read` *is* the loop's ``time()``, so a joint or a leg
  reading the clock calls it directly, and :func:`virtual_clock_of` finds it behind a reader.
- :class:`TickHeap` is the heap of periodic ticks: one :class:`TickTimer` per periodic job,
  re-armed for each tick with an entry ``(when, -rate_hz, serial, generation, timer)``. The
  tuple order *is* the tie order documented in :mod:`hexotica.runtime.virtual`: at one instant
  faster rates first, then older timers first. Cancelling or re-arming bumps the timer's
  generation, and a popped entry of another generation is skipped (lazy deletion).
- :meth:`TickHeap.run` runs the ticks due up to a limit, back to back, and stops as soon as
  one of them made the loop's ready queue non-empty or armed an asyncio timer earlier than the
  next tick: the selector calls it when the loop would otherwise wait.
- :class:`LoopCore` is the virtual selector's wait (poll, run ticks, or jump the clock) and
  one whole iteration of the loop, :meth:`LoopCore.run_once`: asyncio's
  ``BaseEventLoop._run_once`` step for step (the same cancelled-timer clean-up, the same
  timeout, the same timers moved to the ready queue, the same callbacks run in the same
  order), with the virtual selector's wait called directly and the file-descriptor count
  kept rather than asked for. The loop runs it in place of its own ``_run_once`` outside
  debug mode, and everything happens exactly as with asyncio's (a test walks the robot both
  ways and compares, bit for bit); it is the same code in the pure build, and C in the
  compiled one.
"""

from __future__ import annotations

import contextvars
import heapq
import math
from collections.abc import Callable
from typing import Any, Final, final

from hexotica.virtual_clock import VirtualClock

__all__ = ["LoopCore", "TickHeap", "TickTimer", "VirtualClock", "virtual_clock_of"]

#: with only the loop's wake-up pipe registered, one timeout-0 poll in this many is made
IDLE_POLL_EVERY: Final = 16
#: asyncio's own constants for its cancelled-timer clean-up and the longest select (base_events)
_MIN_SCHEDULED_TIMER_HANDLES: Final = 100
_MIN_CANCELLED_TIMER_HANDLES_FRACTION: Final = 0.5
_MAXIMUM_SELECT_TIMEOUT: Final = 24 * 3600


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
                first: float = scheduled[0]._when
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


@final
class LoopCore:
    """The virtual selector's wait and the virtual loop's iteration (see the module docstring).

    ``real`` is the real selector (polled with timeout 0 only, or blocking when nothing at all
    is scheduled); ``extra`` is how many file descriptors beyond the loop's own wake-up pipe
    are registered on it (kept by :class:`~hexotica.runtime.virtual.VirtualSelector`).
    """

    __slots__ = ("_loop", "_poll_cost", "_polls", "_wake_latency", "clock", "extra", "real",
                 "ticks")

    def __init__(self, clock: VirtualClock, real: Any,
                 wake_latency: Callable[[], float] | None, poll_cost: float) -> None:
        self.clock = clock
        self.real = real
        self.ticks = TickHeap()
        self.extra = 0
        self._wake_latency = wake_latency
        self._poll_cost = poll_cost
        self._polls = 0
        self._loop: Any = None

    def attach(self, loop: Any) -> None:
        """Bind to the asyncio loop whose timers, ready queue and stop flag are consulted."""
        self._loop = loop

    def select(self, timeout: float | None) -> list[Any]:
        """What the loop's selector returns for a wait of ``timeout`` (see
        :mod:`hexotica.runtime.virtual`): a poll when callbacks are ready, else the ticks due
        first, else a jump of the clock to the earliest timer (or a real blocking wait when
        nothing is scheduled)."""
        if timeout is not None and timeout <= 0:
            if self._poll_cost:
                self.clock.now += self._poll_cost
            if self.extra <= 0:
                self._polls += 1
                if self._polls % IDLE_POLL_EVERY:
                    return []
            polled: list[Any] = self.real.select(0)
            return polled
        if self.extra > 0:
            ready: list[Any] = self.real.select(0)
            if ready:
                return ready
        clock = self.clock
        if self.ticks.entries:
            limit = math.inf if timeout is None else clock.now + timeout
            if self.ticks.run(self._loop, clock, limit):
                return []
        if timeout is None:
            waited: list[Any] = self.real.select(None)
            return waited
        target = clock.now + timeout
        heap = self._loop._scheduled
        if heap:
            # The loop computed timeout = when - now; land on `when` itself, free of rounding.
            when: float = heap[0]._when
            if when - clock.now <= timeout:
                target = when
        latency = self._wake_latency
        if latency is not None:
            target += latency()
        if target > clock.now:
            clock.now = target
        clock.jumps += 1
        return []

    def run_once(self) -> None:
        """One iteration of the loop: asyncio's ``BaseEventLoop._run_once``, step for step,
        outside debug mode, with :meth:`select` as the selector."""
        loop = self._loop
        scheduled: list[Any] = loop._scheduled
        count = len(scheduled)
        if (count > _MIN_SCHEDULED_TIMER_HANDLES
                and loop._timer_cancelled_count / count > _MIN_CANCELLED_TIMER_HANDLES_FRACTION):
            kept: list[Any] = []
            for handle in scheduled:
                if handle._cancelled:
                    handle._scheduled = False
                else:
                    kept.append(handle)
            heapq.heapify(kept)
            loop._scheduled = scheduled = kept
            loop._timer_cancelled_count = 0
        else:
            while scheduled and scheduled[0]._cancelled:
                loop._timer_cancelled_count -= 1
                handle = heapq.heappop(scheduled)
                handle._scheduled = False
        ready = loop._ready
        clock = self.clock
        events: list[Any]
        if ready or loop._stopping:
            events = self.select(0)
        elif scheduled:
            wait: float = scheduled[0]._when - clock.now
            events = self.select(min(max(0.0, wait), _MAXIMUM_SELECT_TIMEOUT))
        else:
            events = self.select(None)
        if events:
            loop._process_events(events)
        events = []
        end_time = clock.now + loop._clock_resolution
        while scheduled:
            handle = scheduled[0]
            if handle._when >= end_time:
                break
            handle = heapq.heappop(scheduled)
            handle._scheduled = False
            ready.append(handle)
        for _ in range(len(ready)):
            handle = ready.popleft()
            if handle._cancelled:
                continue
            handle._run()
