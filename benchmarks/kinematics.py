"""Thin runner: ``hexotica bench kinematics``, writing benchmarks/results/kinematics.json."""

import sys
from pathlib import Path

from hexotica.cli import main

if __name__ == "__main__":
    out = Path(__file__).parent / "results" / "kinematics.json"
    sys.exit(main(["bench", "kinematics", "--json", str(out), *sys.argv[1:]]))
