"""Runner: ``python benchmarks/kinematics.py`` = ``hexotica bench kinematics --json ...``."""

import sys
from pathlib import Path

from hexotica.app.cli import main

if __name__ == "__main__":
    out = Path(__file__).with_name("kinematics.json")
    sys.exit(main(["bench", "kinematics", "--json", str(out), *sys.argv[1:]]))
