"""``hexotica drive`` on the fake robot, for the pseudo-terminal test (until hexotica.Robot)."""

import sys

from hexotica.cli import drive, main
from tests.cli.fake_robot import fake_robot

drive.open_robot = lambda args: fake_robot()  # type: ignore[assignment]
sys.exit(main(["drive", *sys.argv[1:]]))
