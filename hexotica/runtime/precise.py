"""Precise timing: a microsecond-timeout loop, and a hybrid sleep-then-yield wait for any loop.

Theory of operation
-------------------
Two things make an asyncio timer late on Linux:

1. CPython's epoll and poll selectors round every timeout *up* to whole milliseconds, so a timer
   on the default loop fires 0..1 ms late before the OS even starts waking the thread.
   ``select()`` takes a ``timeval``: :class:`PreciseEventLoop` is the standard selector loop on
   ``selectors.SelectSelector``, which removes that rounding (measured here: p50 565 us -> 110 us),
   and it lowers the thread's timer slack, the up-to-50 us by which Linux defers wake-ups.
2. The OS (a shared VM here) wakes a sleeping thread 60-100 us late at the median, with a long
   tail. No timeout fixes that; only being awake already does. :class:`HybridWait` sleeps until a
   *margin* before the deadline, then yields to the loop (``sleep(0)``, or ``call_soon`` in a
   callback) until the deadline has passed. Other tasks and I/O keep running while it spins,
   because every spin iteration is a full loop iteration.

The margin trades CPU for precision. Adaptive mode (the default) keeps the last ``window``
*oversleeps* (how late the coarse sleep woke) and picks the margin that covers their
``quantile`` (p99 by default), lowered if needed so that the spinning predicted from the same
samples stays within ``spin_budget`` of the schedule's period; the spin actually measured feeds
back (a tick that finds its deadline already inside the margin spins without a sleep sample).
It adapts on every deadline, not on wakes, so a margin too wide to sleep still comes down. The
cost is reported beside the precision: :attr:`HybridWait.spin_fraction`.

On a virtual loop a hybrid wait is a plain timer wait: spinning would never see the clock move.
"""

from __future__ import annotations

import asyncio
import ctypes
import math
import selectors
import sys
import threading
from collections.abc import Coroutine
from typing import Any, TypeVar, final

T = TypeVar("T")


class PreciseEventLoop(asyncio.SelectorEventLoop):
    """The standard selector event loop on ``select()``, whose timeouts have microsecond resolution.

    ``timer_slack_ns`` (Linux; default 1 ns, None leaves it alone): the kernel may defer a
    sleeping thread's wake-up by its *timer slack* (50 us by default) to batch wake-ups; the loop
    sets the slack of the thread that creates it while it is open and restores it on
    :meth:`close`. Measured here it halves the median oversleep of a 500 us sleep (95 -> 45 us).

    ``select()`` handles file descriptors below ``FD_SETSIZE`` (1024) only: fine for a robot's few
    serial ports and sockets, not for a server with thousands of connections.
    """

    #: FixedRateTask reads this: its default wait here is an adaptive :class:`HybridWait`.
    prefers_hybrid_wait = True

    def __init__(self, *, timer_slack_ns: int | None = 1) -> None:
        super().__init__(selectors.SelectSelector())
        self._slack_thread = threading.get_ident()
        self._slack_before = None if timer_slack_ns is None else _set_timer_slack(timer_slack_ns)

    @property
    def timer_slack_ns(self) -> int | None:
        """The calling thread's timer slack now (Linux), None where it cannot be read."""
        return _get_timer_slack()

    def close(self) -> None:
        if self._slack_before is not None and threading.get_ident() == self._slack_thread:
            _set_timer_slack(self._slack_before)
            self._slack_before = None
        super().close()


_PR_SET_TIMERSLACK, _PR_GET_TIMERSLACK = 29, 30


def _prctl() -> Any:
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


def _get_timer_slack() -> int | None:
    prctl = _prctl()
    value = -1 if prctl is None else int(prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0))
    return value if value >= 0 else None


def _set_timer_slack(ns: int) -> int | None:
    """Set this thread's timer slack; return the previous value (None: not supported here)."""
    before = _get_timer_slack()
    prctl = _prctl()
    if before is None or prctl is None or prctl(_PR_SET_TIMERSLACK, max(1, ns), 0, 0, 0) != 0:
        return None
    return before


def precise_loop_factory(*, timer_slack_ns: int | None = 1) -> PreciseEventLoop:
    """A new :class:`PreciseEventLoop`; usable as ``asyncio.Runner(loop_factory=...)``."""
    return PreciseEventLoop(timer_slack_ns=timer_slack_ns)


def run_precise(main: Coroutine[Any, Any, T], *, debug: bool = False) -> T:
    """Run ``main`` to completion on a :class:`PreciseEventLoop`, like :func:`asyncio.run`."""
    with asyncio.Runner(debug=debug, loop_factory=precise_loop_factory) as runner:
        return runner.run(main)


@final
class HybridWait:
    """Sleep until ``margin`` before a deadline, then yield to the loop until it is due.

    ``margin=None`` (default) adapts the margin as the module docstring says, starting from
    ``initial_margin``; a number fixes it. ``spin_budget`` is the fraction of one core that the
    adaptive margin may spend spinning (0.12 = 12%); ``max_margin`` bounds it in any case.

    One instance serves one periodic waiter (its statistics assume a single sequence of waits);
    give each :class:`~hexotica.runtime.FixedRateTask` its own.
    """

    __slots__ = (
        "_adaptive",
        "_first_deadline",
        "_guard",
        "_last_deadline",
        "_max_margin",
        "_min_gap",
        "_oversleep",
        "_quantile",
        "_scale",
        "_since_update",
        "_span_at_update",
        "_spin_at_update",
        "_spin_budget",
        "_update_every",
        "_window",
        "late_wakes",
        "margin",
        "spin_time",
        "waits",
    )

    def __init__(
        self,
        margin: float | None = None,
        *,
        initial_margin: float = 150e-6,
        spin_budget: float = 0.12,
        quantile: float = 0.99,
        guard: float = 10e-6,
        max_margin: float = 2e-3,
        window: int = 512,
        update_every: int = 64,
    ) -> None:
        if margin is not None and margin < 0:
            raise ValueError(f"margin must be >= 0 s, got {margin}")
        if not 0 < spin_budget <= 1:
            raise ValueError(f"spin_budget must be within (0, 1], got {spin_budget}")
        if not 0 < quantile <= 1:
            raise ValueError(f"quantile must be within (0, 1], got {quantile}")
        self._adaptive = margin is None
        #: the current margin, seconds
        self.margin = min(initial_margin, max_margin) if margin is None else margin
        self._spin_budget = spin_budget
        self._quantile = quantile
        self._guard = guard
        self._max_margin = max_margin
        self._window = window
        self._update_every = update_every
        self._oversleep: list[float] = []
        self._since_update = 0
        #: the schedule seen through coarse_time(): its span, and its period (smallest gap)
        self._first_deadline = math.nan
        self._last_deadline = math.nan
        self._min_gap = math.inf
        #: feedback on the measured spin: < 1 while spinning exceeded the budget
        self._scale = 1.0
        self._spin_at_update = 0.0
        self._span_at_update = 0.0
        #: coarse sleeps so far, and those that woke after the deadline already
        self.waits = 0
        self.late_wakes = 0
        #: seconds spent yielding until deadlines
        self.spin_time = 0.0

    @property
    def adaptive(self) -> bool:
        return self._adaptive

    def __repr__(self) -> str:
        mode = "adaptive" if self._adaptive else "fixed"
        return (
            f"<HybridWait {mode} margin={self.margin * 1e6:.0f}us waits={self.waits} "
            f"late={self.late_wakes} spin={self.spin_fraction:.1%}>"
        )

    @property
    def _span(self) -> float:
        return self._last_deadline - self._first_deadline

    @property
    def spin_fraction(self) -> float:
        """Time spent spinning / time covered by the deadlines so far: the CPU this wait costs."""
        span = self._span
        return self.spin_time / span if span > 0 else math.nan

    def coarse_time(self, deadline: float) -> float:
        """When to set the coarse timer for ``deadline`` (called once per deadline; hot path)."""
        last = self._last_deadline
        if last != last:  # nan: the first deadline
            self._first_deadline = deadline
        elif 0 < deadline - last < self._min_gap:
            self._min_gap = deadline - last
        self._last_deadline = deadline
        if self._adaptive:
            # Updating here, not on wakes, so that a margin too wide to ever sleep still adapts.
            self._since_update += 1
            if self._since_update >= self._update_every:
                self._since_update = 0
                self._update_margin()
        return deadline - self.margin

    def woke(self, armed_at: float, now: float, deadline: float) -> None:
        """Account a coarse sleep, set for ``armed_at``, that woke at ``now`` (hot path)."""
        self.waits += 1
        if now >= deadline:
            self.late_wakes += 1
        if self._adaptive:
            samples = self._oversleep
            samples.append(now - armed_at)
            if len(samples) > self._window:
                del samples[0]

    def spun(self, seconds: float) -> None:
        """Account ``seconds`` spent yielding until the deadline."""
        self.spin_time += seconds

    def _update_margin(self) -> None:
        interval = self._min_gap
        if not self._oversleep or interval == math.inf:
            return
        budget = self._spin_budget
        # Feedback: ticks that found the deadline already within the margin spin without a
        # sleep sample, so the prediction below can undershoot; measured spin corrects it.
        span, spin = self._span, self.spin_time
        window_span = span - self._span_at_update
        if window_span > 0:
            measured = (spin - self._spin_at_update) / window_span
            if measured > budget:
                self._scale *= budget / measured
            else:
                self._scale = min(1.0, self._scale * 1.05)
        self._span_at_update, self._spin_at_update = span, spin
        samples = sorted(self._oversleep)
        n = len(samples)
        wanted = samples[min(n - 1, math.ceil(self._quantile * n) - 1)] + self._guard
        allowed = _margin_for_spin(samples, budget * interval)
        target = min(wanted, allowed, self._max_margin, 0.9 * interval)
        self.margin = max(0.0, target * self._scale)

    async def sleep_until(self, deadline: float) -> None:
        """Return at the first loop iteration at or after ``deadline`` (loop time)."""
        loop = asyncio.get_running_loop()
        if getattr(loop, "is_virtual", False):
            await asyncio.sleep(max(0.0, deadline - loop.time()))
            return
        coarse = self.coarse_time(deadline)
        now = loop.time()
        if coarse > now:
            fut: asyncio.Future[None] = loop.create_future()
            handle = loop.call_at(coarse, _resolve, fut)
            try:
                await fut
            finally:
                handle.cancel()
            now = loop.time()
            self.woke(coarse, now, deadline)
        start = now
        while now < deadline:
            await asyncio.sleep(0)
            now = loop.time()
        self.spun(now - start)


def _margin_for_spin(sorted_oversleep: list[float], spin_allowed: float) -> float:
    """The largest margin M whose mean spin, mean(max(0, M - oversleep)), is ``spin_allowed``."""
    n = len(sorted_oversleep)
    prefix = 0.0
    for j, s in enumerate(sorted_oversleep):
        # For M in [s_j, s_j+1]: mean spin = ((j + 1) * M - sum(s_0..s_j)) / n.
        prefix += s
        upper = sorted_oversleep[j + 1] if j + 1 < n else math.inf
        m = (spin_allowed * n + prefix) / (j + 1)
        if m <= upper:
            return max(m, s)
    return math.inf  # pragma: no cover - the last segment is unbounded


def _resolve(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)
