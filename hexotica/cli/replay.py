"""``hexotica replay FILE.mcap``: play a recording back in the live view.

It reads the recording (``hexotica walk --record``, :func:`hexotica.record.read_recording`),
prints what it holds, and serves the view of it (``--view``, default 127.0.0.1:8765) with
play, pause, seek and speed on the page instead of the driving keys. The robot description is
the one recorded with the run, else ``--robot`` (else the packaged one). It serves until Ctrl-C
(exit 0), SIGTERM (the view closed, exit 143), or for ``--seconds`` of wall time.

Exit status: 0; 1 when the file cannot be read as a recording, holds no snapshot, or the
address cannot be served; 2 for bad options.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from hexotica.cli import UsageError
from hexotica.cli.ending import sigterm_cancels
from hexotica.cli.viewing import add_view_option, check_view, viewing

if TYPE_CHECKING:
    from hexotica.control.description import RobotDescription
    from hexotica.node.telemetry import Snapshot
    from hexotica.view import Replay



def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="FILE.mcap", help="the recording")
    add_view_option(parser, required=True)
    parser.add_argument("--speed", type=float, default=1.0, metavar="X",
                        help="playback speed (default 1: as recorded)")
    parser.add_argument("--paused", action="store_true", help="start paused at the beginning")
    parser.add_argument("--seconds", type=float, metavar="S",
                        help="serve for S seconds, then exit (default: until Ctrl-C)")
    parser.add_argument("--robot", type=Path, metavar="FILE",
                        help="robot description, if the recording carries none")


def _check(args: argparse.Namespace) -> None:
    check_view(args)
    if not (math.isfinite(args.speed) and 0.01 <= args.speed <= 100):
        raise UsageError(f"--speed must be within 0.01..100, got {args.speed}")
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise UsageError(f"--seconds must be a finite number > 0, got {args.seconds}")


def read(path: Path) -> tuple[list[Snapshot], RobotDescription | None, bool]:
    """The snapshots of the recording at ``path``, the description recorded with it, and
    whether it holds the measured twist (``/hexotica/twist/measured``)."""
    from hexotica.record import read_recording

    rec = read_recording(path)
    if rec.damage:  # what came before the damage is replayed
        print(f"hexotica replay: warning: {path}: {rec.damage}", file=sys.stderr)
    return list(rec.snapshots), rec.desc, bool(rec.twists)


def run(args: argparse.Namespace) -> int:
    _check(args)
    from hexotica.errors import HexoticaError
    from hexotica.view import Replay

    snapshots, desc, measured = read(args.file)
    if not snapshots:
        raise HexoticaError(f"{args.file}: the recording holds no snapshots to replay")
    if desc is None:
        from hexotica.control import description

        desc = description.load(args.robot)
    replay = Replay(snapshots, desc, playing=not args.paused, speed=args.speed)
    twist = ("the measured twist recorded" if measured else
             "no measured twist recorded (the page measures it from the recorded poses)")
    print(f"hexotica replay: {args.file}: {len(snapshots)} snapshots, "
          f"{replay.start:.2f}..{replay.end:.2f} s, gait {snapshots[0].gait}; {twist}",
          file=sys.stderr)
    try:
        asyncio.run(serve(replay, args.view, seconds=args.seconds))
    except KeyboardInterrupt:
        print("hexotica replay: stopped", file=sys.stderr)
    return 0


async def serve(replay: Replay, address: tuple[str, int], *, seconds: float | None = None
                ) -> None:
    """Serve the view of ``replay`` at ``address`` for ``seconds`` (None: until cancelled;
    SIGTERM ends it with :class:`~hexotica.cli.Terminated`)."""
    async with sigterm_cancels(), viewing(replay, address):
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(seconds):
                await asyncio.Event().wait()
