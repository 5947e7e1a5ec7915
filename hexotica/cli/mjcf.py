"""``hexotica mjcf``: write the MuJoCo model (MJCF) of the robot description (to stdout by
default).

The model is the one ``--physics mujoco`` walks (:mod:`hexotica.control.mjcf`): the body as a
free body with its mass and inertia, 18 hinges with their motors, feet with friction on a
floor, and the keyframe ``stand`` a walk starts from. Its joint, actuator and link names are the
URDF's (``front_right_coxa`` ...). Exit status: 0 written; 1 the description or the output file
could not be read or written; 2 bad options.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hexotica.cli.options import write_text


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", type=Path, metavar="FILE",
                        help="robot description (default: the packaged one)")
    parser.add_argument("--output", "-o", type=Path, metavar="FILE",
                        help="the MJCF file to write (default: standard output)")
    parser.add_argument("--name", default="hexotica",
                        help="the MJCF model name (default: hexotica)")


def run(args: argparse.Namespace) -> int:
    from hexotica.control import description
    from hexotica.control.mjcf import mjcf

    write_text(args.output, lambda: mjcf(description.load(args.robot), args.name))
    return 0
