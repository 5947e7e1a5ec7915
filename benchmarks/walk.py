"""Thin runner: ``python benchmarks/walk.py [ARGS]`` is ``hexotica bench walk [ARGS]``.

The benchmark lives in hexotica/bench/walk.py. Results go to benchmarks/results/walk.json.
Build the compiled variant first (or pass ``--build``): ``python benchmarks/build_compiled.py``.
"""

import sys
from pathlib import Path

from hexotica.cli import main

if __name__ == "__main__":
    out = Path(__file__).resolve().parent / "results" / "walk.json"
    sys.exit(main(["bench", "walk", "--json", str(out), *sys.argv[1:]]))
