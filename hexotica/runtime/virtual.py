"""Virtual time: an asyncio loop whose clock jumps to the next timer whenever nothing is ready.

Theory of operation
-------------------
asyncio's ``BaseEventLoop._run_once`` asks its selector to wait ``timeout`` seconds: 0 when
callbacks are ready, the distance to the earliest timer when only timers are pending, ``None`` when
there is nothing at all. :class:`VirtualEventLoop` keeps the standard loop and swaps the selector
for one that, instead of sleeping, first polls the real file descriptors with timeout 0 and, if
none is ready, advances the loop's virtual clock to that earliest timer and returns at once. The
loop then finds the timer due and runs it. Nothing else of asyncio is replaced, so ``sleep``,
``wait_for``/``timeout``, queues, events, locks, and streams over socketpairs or in-memory
transports all work, at the CPU's speed.

Rules kept:

- Time moves only when the loop would otherwise block; code that runs never sees the clock move
  (a step costs zero virtual time). Same program, same timeline, on every run.
- The clock lands *exactly* on the timer's ``when`` (read from the loop's timer heap), so deadlines
  computed as ``start + k / rate`` are hit to the bit, not to a rounding error.
- A wait with no timer at all (``timeout is None``) really blocks on the real selector: only another
  thread or a real file descriptor can end it, exactly as on a real loop. Threads
  (``run_in_executor``, ``to_thread``) run in real time; virtual time does not wait for them.
- ``wake_latency`` (optional, seeded by the caller) is added to every jump, to replay an OS that
  wakes late, deterministically; ``poll_cost`` makes busy loop iterations cost time, so that a
  busy-wait can be tested too.
- Real I/O is data the kernel already holds (a socketpair's peer wrote it): it is seen by the
  zero-timeout poll before any jump, so it arrives at the same virtual instant on every run.

Periodic ticks (the fast path)
------------------------------
A periodic job (a :class:`~hexotica.runtime.FixedRateTask` with a plain callable step) asks
:meth:`VirtualEventLoop.tick_timer` for a :class:`TickTimer`: one re-armable timer on the
loop's own *tick heap*, beside asyncio's. No ``TimerHandle`` per tick, no trip through the
ready queue: when the loop would wait (nothing ready), the selector first runs, back to back,
every tick due no later than asyncio's earliest timer, setting the clock to each tick's time;
it hands control back to the loop as soon as a tick queued a callback (``call_soon``, a future
resolved) or made an earlier timer, so everything else runs at the same virtual instant as it
would have. The order at one instant is explicit and the same on every run:

1. callbacks already ready (what the loop's ready queue holds) run first;
2. then the ticks due at that instant, **faster rates first** (a 1 kHz PD step before a
   100 Hz trajectory step before a 50 Hz gait handler), equal rates in the order their timers
   were made (the order the tasks started);
3. then asyncio timers due at that instant (``call_at``, ``sleep``, timeouts), in asyncio's
   own order.

A tick runs in the :mod:`contextvars` context its timer was made in; an exception from it goes
to the loop's exception handler, as a callback's would. The fast path is off (tick_timer
returns None and tasks use plain ``call_at``) in debug mode and with ``wake_latency`` or
``poll_cost``, which model a loop that wakes per timer.
"""

from __future__ import annotations

import asyncio
import selectors
from collections.abc import Callable, Coroutine, Mapping
from typing import TYPE_CHECKING, Any, TypeVar

from hexotica.runtime.ticks import IDLE_POLL_EVERY, LoopCore, TickTimer, VirtualClock

if TYPE_CHECKING:
    from _typeshed import FileDescriptorLike as _FileObj

T = TypeVar("T")

__all__ = ["IDLE_POLL_EVERY", "VirtualEventLoop", "VirtualSelector", "run_virtual",
           "virtual_loop_factory"]


class VirtualSelector(selectors.BaseSelector):
    """A selector that advances a virtual clock instead of sleeping (wraps a real selector).

    The loop's own wake-up pipe is registered at construction; while it is the only file
    descriptor, the real poll is skipped on timer waits (a callback queued from another thread
    is still seen: ``call_soon_threadsafe`` appends to the ready queue, which the next loop
    iteration drains with a real poll of timeout 0). A poll of timeout 0 (callbacks are ready)
    is made every time while other descriptors are registered; with the wake-up pipe alone, one
    in :data:`IDLE_POLL_EVERY` (the pipe only carries wake-ups and signals, which can wait a few
    iterations; a busy simulation makes a thousand such polls a simulated second). The wait
    itself is :meth:`LoopCore.select <hexotica.runtime.ticks.LoopCore.select>`.
    """

    def __init__(
        self,
        clock: VirtualClock,
        wake_latency: Callable[[], float] | None = None,
        poll_cost: float = 0.0,
    ) -> None:
        self._real = selectors.DefaultSelector()
        self._baseline = 0
        #: the wait, the tick heap and the loop iteration (compiled in the compiled build)
        self.core = LoopCore(clock, self._real, wake_latency, poll_cost)
        #: the periodic ticks (see the module docstring)
        self.ticks = self.core.ticks

    def attach(self, loop: asyncio.AbstractEventLoop) -> None:
        """Bind to the loop whose timer heap the clock jumps to; the current fds are its own."""
        self.core.attach(loop)
        self._baseline = len(self._real.get_map())
        self._count()

    def _count(self) -> None:
        self.core.extra = len(self._real.get_map()) - self._baseline

    def register(self, fileobj: _FileObj, events: int, data: Any = None) -> selectors.SelectorKey:
        key = self._real.register(fileobj, events, data)
        self._count()
        return key

    def unregister(self, fileobj: _FileObj) -> selectors.SelectorKey:
        key = self._real.unregister(fileobj)
        self._count()
        return key

    def modify(self, fileobj: _FileObj, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.modify(fileobj, events, data)

    def get_map(self) -> Mapping[_FileObj, selectors.SelectorKey]:
        return self._real.get_map()

    def close(self) -> None:
        self._real.close()

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        return self.core.select(timeout)


class VirtualEventLoop(asyncio.SelectorEventLoop):
    """A standard selector event loop on a virtual clock (see the module docstring).

    ``start`` is the clock's initial reading; ``wake_latency``, if given, is called once per
    clock jump and its result (seconds, >= 0) added to it. ``poll_cost`` (seconds, default 0)
    is added at every poll that does not wait (a loop iteration with callbacks ready): it
    models the loop's own running time, so that a busy-wait can be tested on virtual time.
    """

    #: FixedRateTask reads this: never busy-wait here, the clock would not move while spinning.
    is_virtual = True
    #: whether an iteration outside debug mode is :meth:`LoopCore.run_once
    #: <hexotica.runtime.ticks.LoopCore.run_once>` (asyncio's own, step for step, with the
    #: virtual wait called directly) rather than asyncio's ``_run_once`` itself; the same
    #: events in the same order either way
    fast_iterations = True

    def __init__(
        self,
        *,
        start: float = 0.0,
        wake_latency: Callable[[], float] | None = None,
        poll_cost: float = 0.0,
    ) -> None:
        self._clock = VirtualClock(start)
        # The clock's own reader is the loop's time(): one call less for every reader of it
        # (asyncio itself, and the simulated joints and legs, thousands of times a second).
        self.time = self._clock.read  # type: ignore[method-assign]
        selector = VirtualSelector(self._clock, wake_latency, poll_cost)
        super().__init__(selector)
        selector.attach(self)
        self._ticks = selector.ticks
        self._core = selector.core
        #: whether :meth:`tick_timer` offers the periodic fast path (see the module docstring)
        self.fast_ticks = wake_latency is None and not poll_cost

    def _run_once(self) -> None:
        if self.fast_iterations and not self.get_debug():
            self._core.run_once()
        else:
            super()._run_once()  # type: ignore[misc]

    def time(self) -> float:  # replaced per instance by the clock's reader (see __init__)
        return self._clock.now

    @property
    def jumps(self) -> int:
        """How many times the clock advanced so far."""
        return self._clock.jumps

    @property
    def ticks_run(self) -> int:
        """How many periodic ticks ran from the tick heap so far."""
        return self._ticks.ticks_run

    def tick_timer(self, callback: Callable[[], object], rate_hz: float) -> TickTimer | None:
        """A :class:`TickTimer` for a periodic ``callback`` at ``rate_hz`` (which orders ties),
        or None when the fast path is off (debug mode, ``wake_latency``, ``poll_cost``, or
        :attr:`fast_ticks` set False): then schedule with ``call_at``."""
        if not self.fast_ticks or self.get_debug():
            return None
        return self._ticks.timer(callback, rate_hz)


def virtual_loop_factory(
    *,
    start: float = 0.0,
    wake_latency: Callable[[], float] | None = None,
    poll_cost: float = 0.0,
) -> VirtualEventLoop:
    """A new :class:`VirtualEventLoop`; usable as ``asyncio.Runner(loop_factory=...)``."""
    return VirtualEventLoop(start=start, wake_latency=wake_latency, poll_cost=poll_cost)


def run_virtual(
    main: Coroutine[Any, Any, T],
    *,
    debug: bool = False,
    start: float = 0.0,
    wake_latency: Callable[[], float] | None = None,
    poll_cost: float = 0.0,
) -> T:
    """Run ``main`` to completion on virtual time, like :func:`asyncio.run`; return its result."""
    with asyncio.Runner(
        debug=debug,
        loop_factory=lambda: VirtualEventLoop(
            start=start, wake_latency=wake_latency, poll_cost=poll_cost
        ),
    ) as runner:
        return runner.run(main)
