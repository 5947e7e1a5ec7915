"""Command-line value checks and output files shared by the subcommands and benchmarks.

Theory of operation
-------------------
Bad command-line use exits 2 with a message that says what is allowed, before anything runs:

- :func:`real` and :func:`integer` build argparse ``type=`` callables for a bounded number.
  A float option is always finite (``nan`` passes every ``<`` test by failing it, and ``inf``
  turns a time limit into none), so ``math.isfinite`` is checked first, then the bounds;
  the message names the allowed range, the same words for every option.
- :func:`check_output` is called for every output path before the measuring starts: a run of
  minutes must not end in a traceback because ``--json`` named a directory. The path must not
  be a directory, the system must take its name (a name longer than the file system's limit,
  255 bytes on most, fails here, not in the write), and its parent directory must exist
  (missing parents are created now, as the write would) and be writable; otherwise
  :class:`~hexotica.cli.UsageError` (exit 2).
- :class:`Bound` and the bounds below are the ranges shared by the commands that drive a line
  (``--rate``, ``--margin``, ``--retries``, ``--baud``): one home for each, so that the master,
  the slave and the hub refuse the same values in the same words.
- :func:`check_plot` is :func:`check_output` for a picture: the file name's suffix must also be
  a format matplotlib writes (``--plot x.txt`` used to fail in ``savefig`` after the whole run).
- :func:`add_loop_option` / :func:`run_on_loop`: the ``--loop precise|default`` choice of the
  commands that talk to a real line (precise by default: the stock epoll loop rounds timers up
  to whole milliseconds, which makes a 1 kHz task skip about one tick in eight).
- :func:`write_output` writes at the end; an ``OSError`` then (disk full, permissions changed
  meanwhile) becomes one :class:`OutputError` line, exit 1. :func:`write_text` is the
  ``--output FILE`` (or standard output) of the commands that print a model (urdf, mjcf).
- :func:`check_turn`: a walk with ``--turn`` must lie inside ``Robot.drive``'s envelope
  (:attr:`hexotica.Robot.limits`), refused before the walk in the options' terms.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import sys
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from hexotica.errors import HexoticaError

if TYPE_CHECKING:
    from hexotica.control.description import RobotDescription

T = TypeVar("T")


def add_loop_option(parser: argparse.ArgumentParser) -> None:
    """``--loop precise|default`` (default precise); run the command with :func:`run_on_loop`."""
    parser.add_argument(
        "--loop",
        choices=("precise", "default"),
        default="precise",
        help="event loop: precise (us timers + sleep-then-yield, holds 1 kHz; ~20%% of a core) "
        "or default (asyncio's own; epoll rounds timers up to whole ms, so a 1 kHz task skips "
        "ticks and transactions are slower)",
    )


def run_on_loop(loop: str, main: Coroutine[Any, Any, T]) -> T:
    """Run ``main`` to completion on the loop ``--loop`` named."""
    if loop == "precise":
        from hexotica.runtime import run_precise

        return run_precise(main)
    return asyncio.run(main)


class OutputError(HexoticaError):
    """An output file could not be written at the end of a run."""


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def _range_text(lo: float | None, hi: float | None, lo_open: bool) -> str:
    parts = [] if lo is None else [f"{'>' if lo_open else '>='} {_num(lo)}"]
    if hi is not None:
        parts.append(f"<= {_num(hi)}")
    return " and ".join(parts)


@dataclass(frozen=True)
class Bound:
    """A closed range (``lo`` excluded with ``lo_open``) for an option's value.

    :meth:`holds` is false for NaN and the infinities; ``str()`` is the allowed range in the
    words :func:`real` and :func:`integer` use ("a finite number > 0 and <= 1000").
    """

    lo: float
    hi: float
    lo_open: bool = False
    whole: bool = False

    def holds(self, value: float) -> bool:
        if not math.isfinite(value) or (self.whole and not float(value).is_integer()):
            return False
        above = value > self.lo if self.lo_open else value >= self.lo
        return above and value <= self.hi

    def __str__(self) -> str:
        kind = "an integer" if self.whole else "a finite number"
        return f"{kind} {_range_text(self.lo, self.hi, self.lo_open)}"


#: Hz, gait handler calls: a period of 100 s at most; above 1 kHz a call cannot even wait for
#: one bus transaction (a period under one tick of the line does not advance the schedule)
RATE_HZ = Bound(0.01, 1000.0)
#: s, the reply deadline allowance for USB/TCP latency (20 ms by default)
MARGIN_S = Bound(0.0, 1.0)
#: retries of one request before its slave counts as unreachable
RETRIES = Bound(0, 100, whole=True)
#: bits per second of a serial line: the range of the robot description's ``bus.baud``
BAUD = Bound(300, 4_000_000, whole=True)


def real(
    lo: float | None = None, hi: float | None = None, *, lo_open: bool = False
) -> Callable[[str], float]:
    """An argparse type: a finite float in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""
    allowed = f"a finite number {_range_text(lo, hi, lo_open)}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {allowed}, got {text!r}") from None
        ok = math.isfinite(value)
        if ok and lo is not None:
            ok = value > lo if lo_open else value >= lo
        if ok and hi is not None:
            ok = value <= hi
        if not ok:
            raise argparse.ArgumentTypeError(f"expected {allowed}, got {text}")
        return value

    return parse


def integer(lo: int | None = None, hi: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer in ``[lo, hi]``."""
    bounded = lo is not None or hi is not None
    allowed = f"an integer {_range_text(lo, hi, False)}" if bounded else "an integer"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {allowed}, got {text!r}") from None
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"expected {allowed}, got {text}")
        return value

    return parse


#: ``--physics`` (walk, drive, soak): the engines the simulated joints can be put in
PHYSICS_ENGINES = ("mujoco",)
NO_MUJOCO = "--physics mujoco needs the mujoco package: pip install 'hexotica[physics]'"


def add_physics_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--physics", choices=PHYSICS_ENGINES, default=None,
                        help="walk the simulated joints in a physics engine's world (mujoco: "
                        "a free body, feet on a floor; the physics extra); default: the "
                        "kinematic joints")


def check_physics(args: argparse.Namespace) -> None:
    """Refuse ``--physics mujoco`` before anything starts when mujoco is not installed."""
    import importlib.util

    from hexotica.cli import UsageError

    if getattr(args, "physics", None) is not None and importlib.util.find_spec("mujoco") is None:
        raise UsageError(NO_MUJOCO)


def check_output(path: Path | None, option: str) -> None:
    """Exit 2 now (UsageError) if ``path`` cannot be written later; ``None`` is no output."""
    from hexotica.cli import UsageError

    if path is None:
        return
    try:
        path.stat()
    except (FileNotFoundError, NotADirectoryError):
        pass  # not there yet (or under a file): the parent is checked below
    except OSError as exc:  # a name too long, a loop of links: the write would fail the same
        raise UsageError(f"{option} {path}: {exc.strerror or exc}") from None
    if path.is_dir():
        raise UsageError(f"{option} {path}: is a directory, expected a file name")
    parent = path.parent
    if not parent.is_dir():
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UsageError(
                f"{option} {path}: cannot create directory {parent}: {exc.strerror or exc}"
            ) from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{option} {path}: cannot write in {parent}")


#: formats matplotlib lists but cannot write on its own (pgf needs a LaTeX installation)
_NEEDS_MORE = frozenset({"pgf"})


def plot_formats() -> list[str] | None:
    """File suffixes (no dot) matplotlib can write here; ``None`` when it is not installed."""
    import importlib.util

    if importlib.util.find_spec("matplotlib") is None:
        return None
    from matplotlib.backend_bases import FigureCanvasBase

    return sorted(set(FigureCanvasBase.get_supported_filetypes()) - _NEEDS_MORE)


def check_plot(path: Path | None, option: str = "--plot") -> None:
    """:func:`check_output`, and the suffix must name a picture format matplotlib writes.

    Without matplotlib only :func:`check_output` applies (the command says it draws nothing,
    or refuses ``option`` itself).
    """
    from hexotica.cli import UsageError

    check_output(path, option)
    if path is None or (formats := plot_formats()) is None:
        return
    suffix = path.suffix.lower().removeprefix(".")
    if suffix not in formats:
        what = f".{suffix} files" if suffix else "a file name without a suffix"
        raise UsageError(
            f"{option} {path}: cannot draw {what}; expected a name ending in "
            + ", ".join(f".{f}" for f in formats)
        )


def write_output(path: Path, write: str | Callable[[Path], object]) -> None:
    """Write ``write`` (text, or a callable given the path) to ``path``.

    An ``OSError`` becomes one :class:`OutputError` line.
    """
    try:
        if isinstance(write, str):
            path.write_text(write)
        else:
            write(path)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc


def write_text(output: Path | None, text_of: Callable[[], str], option: str = "--output") -> None:
    """Write ``text_of()`` to ``output`` (standard output for None or ``-``), the path checked
    first (:func:`check_output`) and the write as :func:`write_output`."""
    path = None if output is None or str(output) == "-" else output
    check_output(path, option)
    text = text_of()
    if path is None:
        sys.stdout.write(text)
    else:
        write_output(path, text)


def check_turn(desc: RobotDescription, gait: str, speed: float, alpha: float,
               turn: float) -> None:
    """A walk at stance ``speed`` mm/s in direction ``alpha`` (rad) turning at ``turn`` rad/s
    must be inside ``drive()``'s envelope in ``gait`` (issue 16); UsageError naming the limit
    otherwise. Nothing to check for a walk that does not turn."""
    if not turn:
        return
    from hexotica.cli import UsageError
    from hexotica.control.steer import check_command

    v = speed / 1000.0
    try:
        check_command(desc, gait, v * math.cos(alpha), v * math.sin(alpha), turn)
    except ValueError as exc:
        raise UsageError(f"--speed/--turn: {exc}") from None
