"""``hexotica urdf``: write the URDF of the robot description (to stdout by default).

The URDF's joint names are the ones recordings use in ``/joint_states``
(``front_right_coxa`` ...), so a viewer given both draws the robot moving; docs/recording.md
says how. Exit status: 0 written; 1 the description or the output file could not be read or
written; 2 bad options.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hexotica.cli.options import write_text


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", type=Path, metavar="FILE",
                        help="robot description (default: the packaged one)")
    parser.add_argument("--output", "-o", type=Path, metavar="FILE",
                        help="the URDF file to write (default: standard output)")
    parser.add_argument("--name", default="hexotica",
                        help="the URDF robot name (default: hexotica)")


def run(args: argparse.Namespace) -> int:
    from hexotica.control import description
    from hexotica.record.urdf import urdf

    write_text(args.output, lambda: urdf(description.load(args.robot), args.name))
    return 0
