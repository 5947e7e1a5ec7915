"""``--record FILE.mcap`` for the commands that run a robot (walk, master, drive).

    add_record_option(parser)                  # in configure()
    check_record(args)                         # in run(), before anything starts (exit 2)
    async with recording(robot, args.record):  # around the run, inside ``async with robot``
        ...

Without ``--record`` the context does nothing. The recording itself is
:class:`hexotica.record.Recorder` (docs/recording.md); a failure to write it is one line, exit
1. :func:`stacked` enters several such contexts as one (``RobotSim.run(around=...)`` takes
one: a recording and a live view together).
"""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import AsyncIterator
from contextlib import AbstractAsyncContextManager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hexotica.cli.options import check_output

if TYPE_CHECKING:
    from hexotica.record.mcap_writer import Recordable


def add_record_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--record", type=Path, metavar="FILE.mcap",
                        help="record the run as MCAP (ROS 2 messages; docs/recording.md)")


def check_record(args: argparse.Namespace) -> None:
    """Exit 2 now if ``--record`` names a file that cannot be written."""
    check_output(args.record, "--record")


def recording(robot: Recordable, path: Path | None) -> AbstractAsyncContextManager[Any]:
    """Record ``robot`` to ``path`` while the block runs; nothing if ``path`` is None."""
    if path is None:
        return contextlib.nullcontext()
    from hexotica.record import Recorder

    return Recorder(robot, path)


@contextlib.asynccontextmanager
async def stacked(*managers: AbstractAsyncContextManager[Any]) -> AsyncIterator[None]:
    """Enter ``managers`` in order as one context; leave them in reverse."""
    async with contextlib.AsyncExitStack() as stack:
        for manager in managers:
            await stack.enter_async_context(manager)
        yield
