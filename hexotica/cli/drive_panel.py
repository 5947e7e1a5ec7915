"""The status panel of ``hexotica drive``: one :class:`~hexotica.node.telemetry.Snapshot` as rich
text, and the screen that shows it.

:func:`render` is pure (a snapshot and a few lines of notes in, a rich ``Text`` out), so a test
can render a made-up snapshot. :class:`Screen` puts it on a terminal, redrawn in place: rich
renders the lines, and a :class:`FrameWriter` writes them from the loop through a non-blocking
descriptor of its own, so a terminal that stops reading costs frames, never the robot's loop
(rich's own ``Live`` writes to stdout, blocking, and would stall every task on it). On anything
else (a pipe, a file) it prints each note as a line and the panel once, at the end, so a
``--script`` run's output reads as a log.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
from collections import deque
from collections.abc import Sequence

from rich.console import Console
from rich.text import Text

from hexotica.control.body import Pose, Twist
from hexotica.control.odometry import TWIST_WINDOW, TwistMeter
from hexotica.node.telemetry import LegPhase, LegSnapshot, Snapshot
from hexotica.node.teleop import KEYS, Action
from hexotica.proto import ErrorCode, Severity

#: how many of the latest notes (keys and what they did) the panel shows
NOTES = 4
#: seconds of poses the panel's measured twist is taken over (the page's and the recording's)
MEASURE_WINDOW = TWIST_WINDOW

_PHASE_STYLE = {LegPhase.STANCE: "green", LegPhase.SWING: "cyan", LegPhase.LIFTED: "yellow",
                LegPhase.IDLE: "dim"}
_SEVERITY_STYLE = {Severity.WARNING: "yellow", Severity.STOP: "red", Severity.FATAL: "bold red"}
_KEY_LABEL = {" ": "space"}
_ACTION_LABEL = {Action.LEFT: "sideways left", Action.RIGHT: "sideways right"}


def pose_text(pose: Pose) -> str:
    return (f"x {pose.x:+.3f} m  y {pose.y:+.3f} m  "
            f"heading {math.degrees(pose.heading):+6.1f} deg")


def twist_text(twist: Twist) -> str:
    return f"vx {twist.vx:+.3f} m/s  vy {twist.vy:+.3f} m/s  wz {twist.wz:+.2f} rad/s"


def keys_help(width: int = 78) -> list[str]:
    """Every key of :data:`~hexotica.node.teleop.KEYS` and what it does, in lines of at most
    ``width`` characters (one entry longer than that is a line of its own)."""
    lines = ["keys:"]
    for k, a in KEYS.items():
        entry = f"{_KEY_LABEL.get(k, k)} {_ACTION_LABEL.get(a, a.value.replace('_', ' '))}"
        if len(lines[-1]) + 2 + len(entry) > width:
            lines.append("     ")
        lines[-1] += "  " + entry
    return lines


def _error(leg: LegSnapshot) -> tuple[str, str]:
    err = leg.error
    if err.severity is Severity.NONE:
        return "-", "dim"
    try:
        num = ErrorCode(err.num).name
    except ValueError:
        num = str(err.num)
    return f"{err.severity.name} {num} j{err.angle}", _SEVERITY_STYLE[err.severity]


def _row(text: Text, label: str, value: str | Text) -> None:
    text.append(f"{label:<9}", "bold")
    text.append(value)
    text.append("\n")


def _legs(text: Text, legs: Sequence[LegSnapshot]) -> None:
    text.append(f"{'leg':<13}{'phase':<8}{'via':>3}  {'in pos':<7}{'alpha':>8}  "
                f"{'speed':>8}  error\n", "bold")
    for leg in legs:
        phase = leg.phase if leg.enabled else LegPhase.LIFTED
        via = "-" if leg.via is None else str(leg.via)
        text.append(f"{leg.name:<13}")
        text.append(f"{phase.value:<8}", _PHASE_STYLE[phase])
        text.append(f"{via:>3}  {'yes' if leg.in_position else 'no':<7}"
                    f"{math.degrees(leg.alpha):>+4.0f} deg  {leg.speed:>3} mm/s  ")
        text.append(*_error(leg))
        text.append("\n")


def render(snap: Snapshot, *, title: str, notes: Sequence[str] = (),
           info: Sequence[str] = (), measured: tuple[Twist, str] | None = None) -> Text:
    """The panel for ``snap``: a header (and the ``info`` lines: where the live view is, what
    is recorded), the body's state, the legs, the bus, the keys, then the ``notes``.

    Plain lines of fixed columns in one :class:`~rich.text.Text`, not rich tables: a table's
    layout costs milliseconds per redraw on the robot's own loop, a Text a fraction of one."""
    text = Text(no_wrap=True, overflow="ellipsis")
    text.append(title, "bold")
    text.append(f"   run time {snap.t:7.2f} s\n")
    for line in info:
        text.append(line + "\n", "dim")
    _row(text, "pose", pose_text(snap.pose) + "  (odometry)")
    if snap.sim is not None:
        margin = snap.sim.stability_margin
        _row(text, "sim", pose_text(snap.sim.pose) + "  (simulated feet)"
             + ("" if math.isnan(margin) else f"  margin {margin:.3f} m"))
    if snap.body_pose is not None:  # the standing body, posed over its feet (pose_body)
        _row(text, "body", f"{snap.body_pose}  (posed over the nominal stance)")
    walking = Text("walking", "green") if snap.walking else Text("standing", "dim")
    _row(text, "command", Text.assemble(twist_text(snap.command), "  ", walking))
    if measured is not None:  # beside the command: what the body did (issue 16)
        _row(text, "measured", f"{twist_text(measured[0])}  ({measured[1]})")
    late = "" if snap.lateness_p99_ms is None else f"  late p99 {snap.lateness_p99_ms:.1f} ms"
    _row(text, "gait", f"{snap.gait}  stance speed {snap.speed:.0f} mm/s  "
                       f"steps {snap.steps}  cycles {snap.cycles}{late}")
    bus = snap.bus
    rtt = ("-" if bus.rtt_p50_ms is None or bus.rtt_p99_ms is None
           else f"{bus.rtt_p50_ms:.2f}/{bus.rtt_p99_ms:.2f} ms")
    _row(text, "bus", f"{bus.requests} requests  {bus.replies} replies  "
                      f"{bus.broadcasts} broadcasts  round trip p50/p99 {rtt}")
    _row(text, "faults", f"{bus.retries} retries  {bus.timeouts} timeouts  {bus.naks} NAKs  "
                         f"{bus.unreachable} unreachable")
    _legs(text, snap.legs)
    text.append("\n".join(keys_help()), "dim")
    for note in notes:
        text.append("\n" + note)
    return text


class FrameWriter:
    """Whole frames to a terminal, redrawn in place, written from the event loop without ever
    blocking it.

    ``fd`` must be non-blocking (:func:`open_terminal` opens the terminal anew for that, so
    stdin, stdout and stderr keep their own mode). :meth:`submit` writes what the terminal
    takes now; the rest of the frame goes out when the fd is writable again (``add_writer``),
    and a frame submitted meanwhile waits, replacing any that waited before it. A terminal that
    reads slowly (a slow link, a paused emulator) sees fewer frames, each one whole; the loop
    never waits for it. Each frame goes back up over the previous one (as many lines as that
    one had), rewrites every line, clears what is left below, and leaves the cursor at the end
    of its last line. The cursor is hidden from the first frame to :meth:`close`.
    """

    HIDE, SHOW = "\x1b[?25l", "\x1b[?25h"

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.written = 0  # frames written whole
        self._loop = asyncio.get_running_loop()
        self._out = b""  # the rest of the frame being written
        self._pending: list[str] | None = None  # the newest frame not yet started
        self._height = 0  # lines of the last frame started
        self._watching = False
        self._dead = False
        self._hidden = False  # the cursor, by the first frame

    def submit(self, lines: list[str]) -> None:
        if self._out:
            self._pending = lines
        else:
            self._queue(self._compose(lines))

    def close(self, last: list[str] | None) -> None:
        """Finish the frame under way, drop one waiting, write ``last`` and a newline, show
        the cursor again: in blocking mode, this once."""
        self._unwatch()
        if self._dead:
            return
        tail = self._out + (b"" if last is None else self._compose(last).encode())
        tail += (("\r\n" + self.SHOW) if self._hidden else "").encode()
        os.set_blocking(self.fd, True)
        with contextlib.suppress(OSError):
            while tail:
                tail = tail[os.write(self.fd, tail):]
        self._out, self._pending = b"", None

    def _compose(self, lines: list[str]) -> str:
        up = f"\r\x1b[{self._height - 1}A" if self._height > 1 else "\r"
        if not self._hidden:
            up, self._hidden = self.HIDE + up, True
        self._height = len(lines)
        return up + "\x1b[K\r\n".join(lines) + "\x1b[K\x1b[J"

    def _queue(self, text: str) -> None:
        self._out = text.encode("utf-8", "replace")
        self._flush()

    def _flush(self) -> None:
        while self._out and not self._dead:
            try:
                n = os.write(self.fd, self._out)
            except BlockingIOError:
                self._watch()
                return
            except OSError:  # the terminal went away: nothing more to show
                self._dead = True
                self._out, self._pending = b"", None
                break
            self._out = self._out[n:]
            if not self._out:
                self.written += 1
                if self._pending is not None:
                    lines, self._pending = self._pending, None
                    self._out = self._compose(lines).encode("utf-8", "replace")
        self._unwatch()

    def _watch(self) -> None:
        if not self._watching:
            self._loop.add_writer(self.fd, self._flush)
            self._watching = True

    def _unwatch(self) -> None:
        if self._watching:
            self._loop.remove_writer(self.fd)
            self._watching = False


def open_terminal(fd: int) -> int | None:
    """A new, non-blocking write descriptor on the terminal that ``fd`` is (its own open file,
    so ``fd``'s blocking mode is left alone), or None where that cannot be done."""
    try:
        return os.open(os.ttyname(fd), os.O_WRONLY | os.O_NOCTTY | os.O_NONBLOCK)
    except (OSError, AttributeError):  # not a terminal, or no ttyname (Windows)
        return None


class Screen:
    """Where the panel goes: redrawn in place on a terminal (:class:`FrameWriter`), a log of
    notes elsewhere."""

    def __init__(self, console: Console, title: str) -> None:
        self.console = console
        self.title = title
        self.notes: deque[str] = deque(maxlen=NOTES)
        #: lines kept under the title (the live view's address, the recording's file)
        self.info: list[str] = []
        self.last: Snapshot | None = None
        #: the body's twist over the last half second, from the simulated feet (or odometry)
        self.meter = TwistMeter(MEASURE_WINDOW)
        self.frames: FrameWriter | None = None
        self._fd: int | None = None
        if console.is_terminal:
            with contextlib.suppress(AttributeError, OSError, ValueError):
                self._fd = open_terminal(console.file.fileno())

    def __enter__(self) -> Screen:
        """Start redrawing (on a terminal: call in the running loop)."""
        if self._fd is not None:
            self.console.file.flush()
            self.frames = FrameWriter(self._fd)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.frames is not None:
            try:
                self.frames.close(None if self.last is None else self.lines(self.last))
            finally:
                os.close(self.frames.fd)
                self.frames = None
        elif self.last is not None:  # the notes are printed already
            self.console.print(render(self.last, title=self.title, info=self.info,
                                      measured=self.measured()), soft_wrap=True)

    def lines(self, snap: Snapshot) -> list[str]:
        """The panel for ``snap`` as terminal lines (styles as escape sequences), cropped to
        the terminal's width and to one line less than its height (a frame taller than the
        screen could not go back up over itself)."""
        text = render(snap, title=self.title, notes=self.notes, info=self.info,
                      measured=self.measured())
        width, height = self.console.size
        with self.console.capture() as capture:
            self.console.print(text, no_wrap=True, overflow="crop", crop=True, end="",
                               width=width)
        return capture.get().split("\n")[: max(1, height - 1)]

    def show(self, snap: Snapshot) -> None:
        """Redraw the panel for ``snap`` (on a terminal; elsewhere it is kept for the end)."""
        self.last = snap
        pose = snap.sim.pose if snap.sim is not None else snap.pose
        self.meter.feed(snap.t, pose.x, pose.y, pose.heading)
        if self.frames is not None:
            self.frames.submit(self.lines(snap))

    def measured(self) -> tuple[Twist, str] | None:
        """The measured twist and where it comes from, once there is one."""
        tw = self.meter.twist()
        if tw is None or self.last is None:
            return None
        source = "simulated feet" if self.last.sim is not None else "odometry"
        return Twist(*tw), f"{source}, {MEASURE_WINDOW:g} s"

    def note(self, text: str) -> None:
        """Add a line under the panel (printed at once when not on a terminal)."""
        self.notes.append(text)
        if self.frames is None:
            self.console.print(text, markup=False, highlight=False, soft_wrap=True)
