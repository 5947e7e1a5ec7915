"""The ``hexotica`` command line.

Each subcommand lives in its own module, which exposes::

    def configure(parser: argparse.ArgumentParser) -> None
    def run(args: argparse.Namespace) -> int            # the exit status

and its one-line help is written in :data:`COMMANDS` (or :data:`BENCHES`), the only place.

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

#: subcommand -> (module, one-line help). The module is imported only when chosen. Each help
#: line is written here and nowhere else: ``hexotica --help`` lists it and ``hexotica NAME
#: --help`` opens with it, without importing any command module.
COMMANDS: dict[str, tuple[str, str]] = {
    "fuzz": ("hexotica.cli.fuzz", "fuzz the protocol decoder with random and mutated byte streams"),
    "bus": ("hexotica.cli.bus",
            "run a bus hub: every TCP connection is one drop on a shared half-duplex line"),
    "slave": ("hexotica.cli.slave",
              "run one leg slave on simulated joints, serving the bus protocol until QUIT"),
    "master": ("hexotica.cli.master",
               "walk the robot: drive slaves in other processes over the bus (master controller)"),
    "walk": ("hexotica.cli.walk",
             "walk the simulated robot: bus, slaves, master and a gait in one process"),
    "soak": ("hexotica.cli.soak",
             "fault campaigns: N simulated walks per fault setting, in parallel"),
    "drive": ("hexotica.cli.drive", "drive the robot from the keyboard: arrows, a/d turn, 1/2/3 "
              "gait, space stops, q quits"),
    "urdf": ("hexotica.cli.urdf",
             "write the URDF of the robot description (body, 6 legs x coxa/femur/tibia)"),
    "mjcf": ("hexotica.cli.mjcf",
             "write the MuJoCo model (MJCF) of the robot description: free body, hinges, feet"),
    "replay": ("hexotica.cli.replay",
               "replay a recording (hexotica walk --record) in the live view: play, pause, seek"),
}

#: ``hexotica bench NAME`` -> (module, one-line help), written once as for :data:`COMMANDS`.
BENCHES: dict[str, tuple[str, str]] = {
    "codec": ("hexotica.bench.codec", "frame encode/decode cost vs pymodbus RTU and pymavlink v2"),
    "bus": ("hexotica.bench.bus",
            "transaction rate over SimBus vs the wire-time limit, and hub round-trip latency"),
    "kinematics": ("hexotica.bench.kinematics",
                   "per-tick cost of the leg kinematics (FK + joint velocities), one leg and six"),
    "master": ("hexotica.bench.master",
               "BusMaster transactions vs the wire-time limit and a bare master, 3 slaves"),
    "record": ("hexotica.bench.record", "cost of --record on a simulated walk (sim s per wall s, "
               "with and without); file size"),
    "jitter": ("hexotica.bench.jitter", "timer lateness at a fixed rate: naive, absolute, "
               "hexotica default/precise, uvloop, cyclictest"),
    "faults": ("hexotica.bench.faults",
               "walk distance vs bus fault rate, old give-up policy vs the silence window"),
    "walk": ("hexotica.bench.walk",
             "whole-robot walk speed: x real time, pure and compiled, bit-identical checks"),
    "steer": ("hexotica.bench.steer",
              "how fast and how well the body answers a new twist: residual travel, 50%/90%"),
    "view": ("hexotica.bench.view",
             "CPU per simulated second with and without the live view and a browser"),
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
