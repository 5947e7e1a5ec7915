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
"""

from __future__ import annotations

import asyncio
import selectors
from collections.abc import Callable, Coroutine, Mapping
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from _typeshed import FileDescriptorLike as _FileObj

T = TypeVar("T")


class _Clock:
    """The virtual clock shared by a loop and its selector."""

    __slots__ = ("jumps", "now")

    def __init__(self, start: float) -> None:
        self.now = start
        #: how many times the clock advanced (one per timer-wait that found nothing ready)
        self.jumps = 0


class VirtualSelector(selectors.BaseSelector):
    """A selector that advances a virtual clock instead of sleeping (wraps a real selector).

    The loop's own wake-up pipe is registered at construction; while it is the only file
    descriptor, the real poll is skipped on timer waits (a callback queued from another thread
    is still seen: ``call_soon_threadsafe`` appends to the ready queue, which the next loop
    iteration drains with a real poll of timeout 0).
    """

    def __init__(
        self,
        clock: _Clock,
        wake_latency: Callable[[], float] | None = None,
        poll_cost: float = 0.0,
    ) -> None:
        self._real = selectors.DefaultSelector()
        self._clock = clock
        self._wake_latency = wake_latency
        self._poll_cost = poll_cost
        self._loop: Any = None
        self._baseline = 0

    def attach(self, loop: asyncio.AbstractEventLoop) -> None:
        """Bind to the loop whose timer heap the clock jumps to; the current fds are its own."""
        self._loop = loop
        self._baseline = len(self._real.get_map())

    def register(self, fileobj: _FileObj, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.register(fileobj, events, data)

    def unregister(self, fileobj: _FileObj) -> selectors.SelectorKey:
        return self._real.unregister(fileobj)

    def modify(self, fileobj: _FileObj, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.modify(fileobj, events, data)

    def get_map(self) -> Mapping[_FileObj, selectors.SelectorKey]:
        return self._real.get_map()

    def close(self) -> None:
        self._real.close()

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        if timeout is not None and timeout <= 0:
            if self._poll_cost:
                self._clock.now += self._poll_cost
            return self._real.select(0)
        if len(self._real.get_map()) > self._baseline:
            ready = self._real.select(0)
            if ready:
                return ready
        if timeout is None:
            return self._real.select(None)
        self._advance(timeout)
        return []

    def _advance(self, timeout: float) -> None:
        clock = self._clock
        target = clock.now + timeout
        heap = getattr(self._loop, "_scheduled", None)
        if heap:
            # The loop computed timeout = when - now; land on `when` itself, free of rounding.
            when: float = heap[0].when()
            if when - clock.now <= timeout:
                target = when
        if self._wake_latency is not None:
            target += self._wake_latency()
        if target > clock.now:
            clock.now = target
        clock.jumps += 1


class VirtualEventLoop(asyncio.SelectorEventLoop):
    """A standard selector event loop on a virtual clock (see the module docstring).

    ``start`` is the clock's initial reading; ``wake_latency``, if given, is called once per
    clock jump and its result (seconds, >= 0) added to it. ``poll_cost`` (seconds, default 0)
    is added at every poll that does not wait (a loop iteration with callbacks ready): it
    models the loop's own running time, so that a busy-wait can be tested on virtual time.
    """

    #: FixedRateTask reads this: never busy-wait here, the clock would not move while spinning.
    is_virtual = True

    def __init__(
        self,
        *,
        start: float = 0.0,
        wake_latency: Callable[[], float] | None = None,
        poll_cost: float = 0.0,
    ) -> None:
        self._clock = _Clock(start)
        selector = VirtualSelector(self._clock, wake_latency, poll_cost)
        super().__init__(selector)
        selector.attach(self)

    def time(self) -> float:
        return self._clock.now

    @property
    def jumps(self) -> int:
        """How many times the clock advanced so far."""
        return self._clock.jumps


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
