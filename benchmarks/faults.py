"""Thin runner: ``python benchmarks/faults.py [ARGS]`` is ``hexotica bench faults [ARGS]``.

The benchmark itself lives in hexotica/bench/faults.py, so it also runs from a fresh install.
Results go to benchmarks/results/faults.json.
"""

import sys
from pathlib import Path

from hexotica.cli import main

if __name__ == "__main__":
    out = Path(__file__).resolve().parent / "results" / "faults.json"
    sys.exit(main(["bench", "faults", "--json", str(out), *sys.argv[1:]]))
