"""Thin runner: ``python benchmarks/steer.py [ARGS]`` is ``hexotica bench steer [ARGS]``.

The benchmark itself lives in hexotica/bench/steer.py, so it also runs from a fresh install.
Results go to benchmarks/results/steer.json, the picture to docs/steer.png.
"""

import sys
from pathlib import Path

from hexotica.cli import main

if __name__ == "__main__":
    root = Path(__file__).resolve().parent
    out = root / "results" / "steer.json"
    png = root.parent / "docs" / "steer.png"
    sys.exit(main(["bench", "steer", "--json", str(out), "--png", str(png), *sys.argv[1:]]))
