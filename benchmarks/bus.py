"""Thin runner: ``python benchmarks/bus.py [ARGS]`` is ``hexotica bench bus [ARGS]``.

The benchmark itself lives in hexotica/bench/bus.py, so it also runs from a fresh install.
Results go to benchmarks/results/bus.json.
"""

import sys
from pathlib import Path

from hexotica.cli import main

if __name__ == "__main__":
    out = Path(__file__).resolve().parent / "results" / "bus.json"
    sys.exit(main(["bench", "bus", "--json", str(out), *sys.argv[1:]]))
