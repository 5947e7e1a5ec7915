"""The virtual clock: the one float a virtual event loop advances, read as a field.

A leaf, like :mod:`hexotica.errors`: it imports nothing of ours, so every layer may name it. The
runtime's :class:`~hexotica.runtime.VirtualEventLoop` owns one (its ``time()`` *is*
:meth:`VirtualClock.read`); a simulated device that is handed one (a joint's fast clock) reads
``now`` without a call, and without importing the runtime. Compiled with the hot modules
(setup.py), so that reading ``now`` is a native field access in the compiled build.
"""

from __future__ import annotations

from typing import final

__all__ = ["VirtualClock"]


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
