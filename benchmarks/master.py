"""Thin runner: ``python benchmarks/master.py [ARGS]`` is ``hexotica bench master [ARGS]``.

The benchmark itself lives in hexotica/bench/master.py, so it also runs from a fresh install.
Results go to benchmarks/results/master.json.
"""

import sys
from pathlib import Path

from hexotica.cli import main

if __name__ == "__main__":
    out = Path(__file__).resolve().parent / "results" / "master.json"
    sys.exit(main(["bench", "master", "--json", str(out), *sys.argv[1:]]))
