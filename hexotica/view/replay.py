"""Playing a recording's snapshots back on the loop's clock: play, pause, seek, speed.

A :class:`Replay` is a feed of :mod:`hexotica.view.server`: :meth:`Replay.items` yields the
snapshots at the pace they were recorded (times scaled by ``speed``), and a :class:`Rewind`
whenever the position jumps (a seek, or play again from the end), carrying the snapshots of the
last ``window`` seconds before the new position so that the page's track and gait diagram are
rebuilt as they were then. Commands come from the page (:meth:`Replay.command`).
"""

from __future__ import annotations

import asyncio
import bisect
import contextlib
import math
from collections.abc import AsyncIterator, Sequence
from dataclasses import dataclass
from typing import Any

from hexotica.control.description import RobotDescription
from hexotica.node.telemetry import Snapshot
from hexotica.view.frames import PHASE_WINDOW

_DUE = 1e-6
#: the playback speeds the page may ask for
SPEEDS = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)


@dataclass(frozen=True, slots=True)
class Rewind:
    """The position jumped: forget the track and phases; ``snapshots`` rebuild them (the last
    one is the snapshot now shown)."""

    snapshots: Sequence[Snapshot]


class Replay:
    """Snapshots ``snapshots`` (in time order) of the robot ``desc`` describes, played back.

    Starts playing at the first snapshot unless ``playing`` is false; stops (paused) at the
    last. ``desc`` is None for the packaged description. ValueError for no snapshots, or for
    snapshots out of time order.
    """

    mode = "replay"

    def __init__(self, snapshots: Sequence[Snapshot], desc: RobotDescription | None = None, *,
                 playing: bool = True, speed: float = 1.0, window: float = PHASE_WINDOW) -> None:
        if not snapshots:
            raise ValueError("nothing to replay: the recording has no snapshots")
        self.snapshots = list(snapshots)
        self.times = [s.t for s in self.snapshots]
        if any(b < a for a, b in zip(self.times, self.times[1:], strict=False)):
            raise ValueError("the recording's snapshots are not in time order")
        if desc is None:
            from hexotica.control import description

            desc = description.load()
        self.desc = desc
        self.window = window
        self.index = 0
        self.playing = playing
        self.speed = _check_speed(speed)
        self._anchor = (self.times[0], 0.0)  # (recording time, loop time) while playing
        self._rewind = True  # the first item rebuilds the page from the first snapshot
        self._changed = asyncio.Event()

    @property
    def start(self) -> float:
        return self.times[0]

    @property
    def end(self) -> float:
        return self.times[-1]

    def position(self) -> float:
        """The recording time now shown (or being reached, while playing)."""
        if not self.playing:
            return self.times[self.index]
        t0, wall0 = self._anchor
        return min(self.end, t0 + (asyncio.get_running_loop().time() - wall0) * self.speed)

    def play(self) -> None:
        if self.index >= len(self.times) - 1:  # at the end: from the start again
            self.index = 0
            self._rewind = True
        self.playing = True
        self._anchor = (self.times[self.index], asyncio.get_running_loop().time())
        self._changed.set()

    def pause(self) -> None:
        self.playing = False
        self._changed.set()

    def seek(self, t: float) -> None:
        """Show the last snapshot at or before recording time ``t`` (clamped to the recording)."""
        if not math.isfinite(t):
            raise ValueError(f"seek to a finite time, got {t}")
        self.index = max(0, bisect.bisect_right(self.times, t) - 1)
        self._anchor = (self.times[self.index], asyncio.get_running_loop().time())
        self._rewind = True
        self._changed.set()

    def set_speed(self, speed: float) -> None:
        position = self.position()
        self.speed = _check_speed(speed)
        self._anchor = (position, asyncio.get_running_loop().time())
        self._changed.set()

    def hello(self) -> dict[str, Any]:
        return {"start": self.start, "end": self.end, "speeds": list(SPEEDS)}

    def status(self) -> dict[str, Any]:
        return {"playing": self.playing, "t": self.times[self.index], "start": self.start,
                "end": self.end, "speed": self.speed}

    async def command(self, msg: dict[str, Any]) -> dict[str, Any]:
        """One message from the page: ``play``, ``pause``, ``toggle``, ``seek`` (with ``t``,
        recording seconds) or ``speed`` (with ``value``). ValueError for anything else."""
        kind = msg.get("type")
        if kind == "play":
            self.play()
        elif kind == "pause":
            self.pause()
        elif kind == "toggle":
            self.pause() if self.playing else self.play()
        elif kind == "seek":
            self.seek(_number(msg.get("t"), "seek needs a time t"))
        elif kind == "speed":
            self.set_speed(_number(msg.get("value"), "speed needs a value"))
        else:
            raise ValueError(f"a replay takes play, pause, toggle, seek or speed, not {kind!r}")
        return {"type": "status", **self.status()}

    async def items(self) -> AsyncIterator[Snapshot | Rewind]:
        """Snapshots as they come due, and a :class:`Rewind` after every jump; never ends."""
        # the clock starts now: played from here, not from when the replay was made
        self._anchor = (self.times[self.index], asyncio.get_running_loop().time())
        while True:
            self._changed.clear()
            if self._rewind:
                self._rewind = False
                t = self.times[self.index]
                lo = bisect.bisect_left(self.times, t - self.window)
                yield Rewind(self.snapshots[lo:self.index + 1])
                continue
            if not self.playing:
                await self._changed.wait()
                continue
            now = self.position()
            nxt = self.index + 1
            # due within a microsecond: the clock's rounding (loop.time() of a long-running
            # process has ulps of 1e-13 s) must not leave a wait too short to move the clock
            if nxt < len(self.times) and self.times[nxt] <= now + _DUE:
                # only the newest due snapshot is shown; the ones in between still feed the
                # track and the gait diagram, so each is yielded
                self.index = nxt
                if nxt == len(self.times) - 1:
                    self.playing = False  # the end: the last frame says so
                yield self.snapshots[nxt]
                continue
            if nxt >= len(self.times):
                self.playing = False
                continue
            delay = (self.times[nxt] - now) / self.speed
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._changed.wait(), max(0.0, delay))


def _check_speed(speed: float) -> float:
    if not (math.isfinite(speed) and 0.01 <= speed <= 100.0):
        raise ValueError(f"replay speed must be within 0.01..100, got {speed}")
    return float(speed)


def _number(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(what)
    return float(value)
