"""Fixed-rate tasks: a step run once per tick, on absolute deadlines from the running loop's clock.

Theory of operation
-------------------
Tick ``k`` is due at ``start + k / rate_hz`` on ``loop.time()``; the deadline is computed from
``k`` every time, never accumulated, so neither a late wake nor float rounding can make the rate
drift (the seed's ``leg_handler`` interrupt had a hardware timer for that; we have arithmetic).

Two engines, picked from the step:

- a plain callable runs straight from a timer callback that re-arms itself with
  ``loop.call_at``: no coroutine, no Task, no Future per tick (the cheap path, 2-4x faster on
  virtual time, and the one meant for control steps);
- a coroutine function runs inside :meth:`FixedRateTask.run`'s own task, awaited once per tick.

On a :class:`~hexotica.runtime.VirtualEventLoop` the callable engine re-arms one
:class:`~hexotica.runtime.virtual.TickTimer` on the loop's tick heap instead of calling
``call_at`` (no Handle per tick); ticks due at the same instant then run faster rates first
(docs/runtime.md, "Ties"). Everything else, the API and the statistics included, is the same.

Waiting for a deadline is a plain timer, or a :class:`~hexotica.runtime.HybridWait` (sleep to a
margin before it, then yield until due). The default, ``wait="auto"``, is hybrid on a
:class:`~hexotica.runtime.PreciseEventLoop` and a plain timer elsewhere: on a host's ordinary
loop we never burn CPU unasked, and on a virtual loop spinning would never see time move.

Overrun (the step ended after the next deadline, or the loop woke after it): with
``Overrun.SKIP`` the latest due tick runs at once and the ones before it are skipped and counted
in ``stats.missed``; there is never a burst. With ``Overrun.CATCH_UP`` every tick runs, in order,
as fast as possible until the schedule is met again.

Lifecycle: IDLE -> (STARTING, after :meth:`start`) -> RUNNING (inside :meth:`run`) -> STOPPED.
:meth:`stop` lets a running step finish
and then makes :meth:`run` return; cancelling the task running :meth:`run` cancels the pending
timer (and, for a coroutine step, the step itself) and leaves nothing scheduled. An exception
from the step stops the task and propagates out of :meth:`run`. A stopped task may run again.
:meth:`run` refuses (ValueError) a rate whose period is too small to move a deadline at the
loop's time (``start + period == start`` in floats: 1e300 Hz), which would otherwise spin.
"""

from __future__ import annotations

import asyncio
import enum
import inspect
import math
from collections.abc import Awaitable, Callable
from time import perf_counter
from typing import Literal, cast, final

from hexotica.runtime.precise import HybridWait
from hexotica.runtime.stats import DEFAULT_WINDOW, TaskStats
from hexotica.runtime.ticks import TickTimer, VirtualClock, virtual_clock_of


class Overrun(enum.Enum):
    """What a late task does about the ticks it missed."""

    #: skip the ticks that are already missed, count them in ``stats.missed``; run the latest
    #: due tick at once (default)
    SKIP = "skip"
    #: run every missed tick, back to back, until the schedule is met again
    CATCH_UP = "catch-up"


class TaskState(enum.Enum):
    IDLE = "idle"
    STARTING = "starting"
    RUNNING = "running"
    STOPPED = "stopped"


WaitArg = HybridWait | Literal["auto"] | None


@final
class FixedRateTask:
    """Call ``step()`` at ``rate_hz`` on absolute deadlines (see the module docstring).

    ``step`` is a plain callable or a coroutine function, called with no argument once per tick.
    ``start_at`` (loop time) is the deadline of tick 0; default: when :meth:`run` begins.
    ``wait`` is ``"auto"``, ``None`` (plain timers) or a :class:`HybridWait` of this task's own.
    ``window`` is the number of recent ticks kept for percentiles.
    """

    def __init__(
        self,
        step: Callable[[], object],
        rate_hz: float,
        *,
        name: str = "",
        overrun: Overrun = Overrun.SKIP,
        start_at: float | None = None,
        wait: WaitArg = "auto",
        window: int = DEFAULT_WINDOW,
    ) -> None:
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz must be a positive finite number, got {rate_hz!r}")
        self.step = step
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz
        self.name = name or getattr(step, "__name__", "fixed-rate task")
        self.overrun = overrun
        self.start_at = start_at
        self.stats = TaskStats(window)
        #: deadline (loop time) of the tick that runs or ran last; nan before the first
        self.deadline = math.nan
        self.state = TaskState.IDLE
        self._wait_arg = wait
        self._wait: HybridWait | None = None
        self._is_coroutine = inspect.iscoroutinefunction(step)
        self._loop: asyncio.AbstractEventLoop  # set by run()
        self._start = 0.0
        self._k = 0
        self._stop_requested = False
        self._handle: asyncio.Handle | TickTimer | None = None
        self._tick: TickTimer | None = None
        self._vclock: VirtualClock | None = None
        self._done: asyncio.Future[None] | None = None
        # The callable engine's step error, kept apart from _done: a step that calls stop()
        # and then raises has already resolved _done, and the error must not be lost.
        self._error: BaseException | None = None
        self._coarse_at = 0.0
        self._spin_from = 0.0

    # -- public API ----------------------------------------------------------------------------

    @property
    def ticks(self) -> int:
        """Steps run so far."""
        return self.stats.ticks

    @property
    def wait(self) -> HybridWait | None:
        """The hybrid wait in use while running (``None``: plain timers)."""
        return self._wait

    def start(self) -> asyncio.Task[None]:
        """Schedule :meth:`run` as a task on the running loop and return it."""
        loop = asyncio.get_running_loop()
        if self.state is not TaskState.RUNNING:
            self.state = TaskState.STARTING
        task = loop.create_task(self.run(), name=self.name)
        task.add_done_callback(self._start_done)
        return task

    def _start_done(self, _: asyncio.Task[None]) -> None:
        # Cancelled before run() began: nothing ran, so nothing else would leave STARTING.
        if self.state is TaskState.STARTING:
            self.state = TaskState.STOPPED
            self._stop_requested = False

    def stop(self) -> None:
        """Let the running step finish, run no further tick, make :meth:`run` return."""
        if self.state not in (TaskState.STARTING, TaskState.RUNNING):
            return
        self._stop_requested = True
        if self._handle is not None:
            self._handle.cancel()
            self._handle = None
        if self._done is not None and not self._done.done():
            self._done.set_result(None)

    async def run(self) -> None:
        """Run ticks in the current task until :meth:`stop`, cancellation, or a step's error."""
        if self.state is TaskState.RUNNING:
            raise RuntimeError(f"{self.name}: already running")
        loop = asyncio.get_running_loop()
        if self._stop_requested:  # stop() came between start() and the task's first step
            self._stop_requested = False
            self.state = TaskState.STOPPED
            return
        start = loop.time() if self.start_at is None else self.start_at
        if not start + self.period > start:
            # Tick k's deadline would equal tick 0's for every k: _slot_at would count forever.
            raise ValueError(
                f"{self.name}: a period of {self.period:g} s does not advance a deadline at "
                f"loop time {start:g} (rate {self.rate_hz:g} Hz is too high for this clock)"
            )
        self.state = TaskState.RUNNING
        self._loop = loop
        self._wait = self._choose_wait(loop)
        self._start = start
        self._k = 0
        self._error = None
        try:
            if self._is_coroutine:
                await self._run_coroutine(loop)
            else:
                self._done = loop.create_future()
                if self._wait is None:
                    make = getattr(loop, "tick_timer", None)
                    self._tick = None if make is None else make(self._fire, self.rate_hz)
                    self._vclock = virtual_clock_of(loop.time)
                self._arm(self._start)
                await self._done
                error = self._step_error()  # read afresh: the step set it while we waited
                if error is not None:
                    raise error
        finally:
            self._error = None
            if self._handle is not None:
                self._handle.cancel()
                self._handle = None
            self._tick = None
            self._vclock = None
            self._done = None
            self._stop_requested = False
            self.state = TaskState.STOPPED

    def _step_error(self) -> BaseException | None:
        return self._error

    def _stop_asked(self) -> bool:
        # A method, not the attribute: mypy keeps an attribute's narrowing across an await, so
        # it took the check after the step for unreachable (the compiled build trusts mypy's
        # types; what mypy proves away is not a safe thing to compile).
        return self._stop_requested

    def __repr__(self) -> str:
        state = self.state.value
        return f"<FixedRateTask {self.name!r} {self.rate_hz:g} Hz {state} {self.stats!r}>"

    # -- schedule arithmetic -------------------------------------------------------------------

    def _deadline_of(self, k: int) -> float:
        return self._start + k / self.rate_hz

    def _slot_at(self, now: float) -> int:
        """The latest tick whose deadline is at or before ``now``."""
        k = max(0, int((now - self._start) * self.rate_hz))
        while self._deadline_of(k + 1) <= now:
            k += 1
        while k > 0 and self._deadline_of(k) > now:
            k -= 1
        return k

    def _due_tick(self, k: int, now: float) -> int:
        """Tick ``k`` is next; under SKIP, skip (and count) those a later due tick supersedes."""
        if self.overrun is Overrun.SKIP and now >= self._deadline_of(k + 1):
            latest = self._slot_at(now)
            self.stats.missed += latest - k
            return latest
        return k

    def _choose_wait(self, loop: asyncio.AbstractEventLoop) -> HybridWait | None:
        if getattr(loop, "is_virtual", False):
            return None
        if self._wait_arg == "auto":
            return HybridWait() if getattr(loop, "prefers_hybrid_wait", False) else None
        return self._wait_arg

    # -- callback engine (plain callables) -----------------------------------------------------

    def _arm(self, deadline: float) -> None:
        tick = self._tick
        if tick is not None:
            tick.arm(deadline)
            self._handle = tick
            return
        wait = self._wait
        if wait is None:
            self._handle = self._loop.call_at(deadline, self._fire)
        else:
            self._coarse_at = coarse = wait.coarse_time(deadline)
            now = self._loop.time()
            if coarse > now:
                self._handle = self._loop.call_at(coarse, self._coarse_wake)
            else:  # already within the margin (tick 0, or after an overrun): no sleep to measure
                self._spin_from = now
                self._handle = self._loop.call_soon(self._spin)

    def _coarse_wake(self) -> None:
        wait = self._wait
        assert wait is not None
        now = self._loop.time()
        deadline = self._deadline_of(self._k)
        wait.woke(self._coarse_at, now, deadline)
        if now >= deadline:
            self._fire()
        else:
            self._spin_from = now
            self._handle = self._loop.call_soon(self._spin)

    def _spin(self) -> None:
        now = self._loop.time()
        if now >= self._deadline_of(self._k):
            assert self._wait is not None
            self._wait.spun(now - self._spin_from)
            self._fire()
        else:
            self._handle = self._loop.call_soon(self._spin)

    def _fire(self) -> None:
        # The hot path of the whole runtime: keep it to plain arithmetic and attribute access.
        self._handle = None
        vclock = self._vclock
        now = vclock.now if vclock is not None else self._loop.time()
        start, rate = self._start, self.rate_hz
        k = self._k
        if now >= start + (k + 1) / rate:
            k = self._due_tick(k, now)
        deadline = start + k / rate
        self.deadline = deadline
        t0 = perf_counter()
        try:
            result = self.step()
            if result is not None and inspect.isawaitable(result):
                if inspect.iscoroutine(result):
                    result.close()
                raise TypeError(
                    f"{self.name}: step returned an awaitable; pass a coroutine function "
                    "(async def) so that the task can await it"
                )
        except Exception as exc:  # the step's error ends run(), like an exception in a task
            self._error = exc
            done = self._done
            if done is not None and not done.done():
                done.set_exception(exc)
            return
        self.stats.record(now - deadline, perf_counter() - t0)
        if self._stop_requested:
            return
        end = vclock.now if vclock is not None else self._loop.time()
        k += 1
        if end > start + k / rate:
            self.stats.overruns += 1
            k = self._due_tick(k, end)
        self._k = k
        self._arm(start + k / rate)

    # -- coroutine engine ----------------------------------------------------------------------

    async def _run_coroutine(self, loop: asyncio.AbstractEventLoop) -> None:
        step = cast(Callable[[], Awaitable[object]], self.step)
        k = 0
        while True:
            await self._sleep_until(loop, self._deadline_of(k))
            if self._stop_requested:
                return
            now = loop.time()
            k = self._due_tick(k, now)
            deadline = self._deadline_of(k)
            self.deadline = deadline
            t0 = perf_counter()
            await step()
            self.stats.record(now - deadline, perf_counter() - t0)
            if self._stop_asked():  # read afresh: the step may have called stop()
                return
            end = loop.time()
            k += 1
            if end > self._deadline_of(k):
                self.stats.overruns += 1
                k = self._due_tick(k, end)
            self._k = k

    async def _sleep_until(self, loop: asyncio.AbstractEventLoop, deadline: float) -> None:
        wait = self._wait
        coarse = deadline if wait is None else wait.coarse_time(deadline)
        slept = coarse > loop.time()
        if slept:
            fut: asyncio.Future[None] = loop.create_future()
            handle = loop.call_at(coarse, _resolve, fut)
            self._done, self._handle = fut, handle
            try:
                await fut
            finally:
                handle.cancel()
                self._done = self._handle = None
        if wait is None or self._stop_requested:
            return
        now = loop.time()
        if slept:  # only a real sleep tells how late the OS wakes us
            wait.woke(coarse, now, deadline)
        start = now
        while now < deadline and not self._stop_requested:
            await asyncio.sleep(0)
            now = loop.time()
        wait.spun(now - start)


def _resolve(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)
