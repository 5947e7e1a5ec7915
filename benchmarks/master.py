"""Thin runner: ``python benchmarks/master.py [ARGS]`` is ``hexotica bench master [ARGS]``.

The benchmark itself lives in hexotica/bench/master.py, so it also runs from a fresh install.
Results go to benchmarks/results/master.json.
"""

import sys

from hexotica.app.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "master", *sys.argv[1:]]))
