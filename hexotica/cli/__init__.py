"""The ``hexotica`` command line.

Each subcommand lives in its own module, which exposes::

    HELP: str                                           # one line for ``hexotica --help``
    def configure(parser: argparse.ArgumentParser) -> None
    def run(args: argparse.Namespace) -> int            # the exit status

Only the chosen subcommand's module is imported, so ``hexotica --help`` stays fast and one
command's heavy imports (matplotlib, uvloop, pymodbus) never slow another. Exit status: 0 on
success, 1 when a run fails (a :class:`~hexotica.errors.HexoticaError`, printed as one line),
2 for bad command-line use (argparse's convention, and :class:`UsageError`), 130 on Ctrl-C
(from the first line of :func:`main` on, imports included), 143 on SIGTERM in a command that
drives legs (:mod:`hexotica.cli.ending`: it brakes first, as on Ctrl-C).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from types import ModuleType

from hexotica import __version__
from hexotica.errors import HexoticaError

#: subcommand -> (module, one-line help). The module is imported only when chosen.
COMMANDS: dict[str, tuple[str, str]] = {
    "fuzz": ("hexotica.cli.fuzz", "fuzz the protocol decoder with random and mutated byte streams"),
    "bus": ("hexotica.cli.bus", "run a bus hub: each TCP connection is a drop on one line"),
    "slave": ("hexotica.cli.slave", "run one leg slave on simulated joints until QUIT"),
    "master": ("hexotica.cli.master", "walk the robot: drive slaves in other processes"),
    "walk": ("hexotica.cli.walk", "walk the simulated robot: bus, slaves, master and gait"),
    "soak": ("hexotica.cli.soak", "fault campaigns: N simulated walks per fault setting"),
    "drive": ("hexotica.cli.drive", "drive the robot from the keyboard, a status panel in place"),
    "urdf": ("hexotica.cli.urdf", "write the URDF of the robot description (for RViz, Foxglove)"),
    "replay": ("hexotica.cli.replay", "replay a recording in the live view: play, pause, seek"),
}

#: ``hexotica bench NAME`` -> (module, one-line help).
BENCHES: dict[str, tuple[str, str]] = {
    "codec": ("hexotica.bench.codec", "frame encode/decode cost vs pymodbus RTU and pymavlink v2"),
    "bus": ("hexotica.bench.bus", "transactions over SimBus vs the wire-time limit; hub latency"),
    "kinematics": ("hexotica.bench.kinematics", "per-tick cost of leg kinematics, 1 and 6 legs"),
    "master": ("hexotica.bench.master", "BusMaster transactions vs the wire-time limit, 3 slaves"),
    "record": ("hexotica.bench.record", "cost of --record on a simulated walk; file size, topics"),
    "jitter": ("hexotica.bench.jitter", "fixed-rate timer lateness vs asyncio, uvloop, cyclictest"),
    "faults": ("hexotica.bench.faults", "walk distance vs bus fault rate, before and after"),
    "walk": ("hexotica.bench.walk", "whole-robot walk speed, pure and compiled, bit-identical"),
    "view": ("hexotica.bench.view", "live view: CPU per simulated second with and without a page"),
}


class UsageError(HexoticaError):
    """Bad command-line use that argparse cannot see (exit status 2)."""


class Terminated(BaseException):
    """The command was ended by SIGTERM, after braking (exit status 143); not an ``Exception``,
    so that nothing on the way out mistakes it for a failure to handle."""


def _load(module: str) -> ModuleType:
    return importlib.import_module(module)


def _build_parser(argv: Sequence[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hexotica",
        description="Hexotica: an asyncio real-time engine that walks a six-legged robot.",
    )
    parser.add_argument("--version", action="version", version=f"hexotica {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    chosen = argv[0] if argv else None
    for name, (module, help_) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_)
        if name == chosen:
            mod = _load(module)
            mod.configure(p)
            p.set_defaults(_run=mod.run)
    bench = sub.add_parser("bench", help="run a benchmark (prints a table, writes JSON)")
    bench_sub = bench.add_subparsers(dest="bench", metavar="BENCHMARK", required=True)
    bench_chosen = argv[1] if chosen == "bench" and len(argv) > 1 else None
    for name, (module, help_) in BENCHES.items():
        p = bench_sub.add_parser(name, help=help_, description=help_)
        if name == bench_chosen:
            mod = _load(module)
            mod.configure(p)
            p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hexotica`` console script; returns the exit status."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    try:
        # (the chosen command's module is imported here: the most of a command's start-up, so
        # a Ctrl-C then is an interruption like any other, not a traceback)
        parser = _build_parser(args_list)
        args = parser.parse_args(args_list)
        try:
            status: int = args._run(args)
        except UsageError as exc:
            parser.exit(2, f"hexotica: error: {exc}\n")
    except HexoticaError as exc:
        print(f"hexotica: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("hexotica: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("hexotica: terminated", file=sys.stderr)
        return 143
    return status


if __name__ == "__main__":
    sys.exit(main())
