"""How a command that drives legs ends: the legs brake first, and SIGTERM ends it as Ctrl-C does.

Theory of operation
-------------------
A command wraps its run in the robot's context, then the recording and the live view (they
need the robot up). Left in that order, the view and the recorder close *before* the robot
brakes, so a page that stopped reading or a slow disk kept the legs walking. Hence:

- :func:`brake_first` is the innermost context of such a command. Leaving it, however the block
  ends, leaves the robot's own context at once: every leg braked (the bus master's emergency
  stop), the slaves QUIT as the robot decides (``quit_on_close``; not after a failure of a
  robot on a line). Only then are the view and the recording closed (each bounded). Leaving the
  robot's context again, further out, does nothing.
- :func:`sigterm_cancels` makes SIGTERM (a service manager, a container's stop, ``timeout``)
  do what Ctrl-C does under ``asyncio.run``: cancel the command's main task, so that every
  context unwinds (the legs brake, the recording is finished with its summary, the view
  closes). The command then raises :class:`~hexotica.cli.Terminated`, which the command line
  prints as ``hexotica: terminated`` and turns into exit status 143 (128 + SIGTERM, what a
  shell reports for a process SIGTERM ended). A second SIGTERM while it unwinds is ignored: the
  braking under way must not be cut short.
- :func:`sigterm_raises` is the same for a command without an event loop (``hexotica soak``):
  SIGTERM raises :class:`~hexotica.cli.Terminated` in the main thread, so that what the command
  started (worker processes) is ended on the way out.
"""

from __future__ import annotations

import asyncio
import signal
import threading
from collections.abc import AsyncIterator, Iterator
from contextlib import asynccontextmanager, contextmanager
from types import FrameType, TracebackType
from typing import Protocol, TypeVar

from hexotica.cli import Terminated


class _Closable(Protocol):
    async def __aexit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                        tb: TracebackType | None) -> object: ...


C = TypeVar("C", bound=_Closable)


@asynccontextmanager
async def brake_first(robot: C) -> AsyncIterator[C]:
    """Leave ``robot``'s context (brake every leg) as this block ends, before whatever
    encloses it (see the module docstring); the block's exception, if any, goes on."""
    try:
        yield robot
    except BaseException as exc:
        await robot.__aexit__(type(exc), exc, exc.__traceback__)
        raise
    else:
        await robot.__aexit__(None, None, None)


@asynccontextmanager
async def sigterm_cancels() -> AsyncIterator[None]:
    """While inside, SIGTERM cancels the current task; the block then ends with
    :class:`~hexotica.cli.Terminated` (see the module docstring). Off the main thread, or
    where the loop has no signals, it does nothing."""
    loop = asyncio.get_running_loop()
    task = asyncio.current_task()
    assert task is not None
    hit = False

    def on_sigterm() -> None:
        nonlocal hit
        if not hit:  # the first one: a second would cut the braking short
            hit = True
            task.cancel()

    try:
        loop.add_signal_handler(signal.SIGTERM, on_sigterm)
    except (NotImplementedError, RuntimeError, ValueError):
        yield
        return
    try:
        yield
    except asyncio.CancelledError:
        if not hit:
            raise
    finally:
        loop.remove_signal_handler(signal.SIGTERM)
    if hit:  # (the block may have ended otherwise meanwhile: it was SIGTERM all the same)
        task.uncancel()
        raise Terminated("terminated")


@contextmanager
def sigterm_raises() -> Iterator[None]:
    """While inside, SIGTERM raises :class:`~hexotica.cli.Terminated` in the main thread (once;
    a second SIGTERM on the way out is ignored). Off the main thread it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hit = False

    def on_sigterm(signum: int, frame: FrameType | None) -> None:
        nonlocal hit
        if not hit:
            hit = True
            raise Terminated("terminated")

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
