"""Thin runner for ``hexotica bench jitter``, writing the figures kept in benchmarks/results/.

    python benchmarks/jitter.py [--rate HZ] [--seconds S] [...]

is ``hexotica bench jitter --json benchmarks/results/jitter.json --plot
benchmarks/results/jitter.png`` plus your arguments. Run benchmarks/setup-peers.sh first to have
cyclictest (the C reference) in the table; uvloop comes with the ``bench`` extra.
"""

import sys
from pathlib import Path

from hexotica.cli import main

RESULTS = Path(__file__).resolve().parent / "results"

if __name__ == "__main__":
    sys.exit(
        main(
            [
                "bench",
                "jitter",
                "--json",
                str(RESULTS / "jitter.json"),
                "--plot",
                str(RESULTS / "jitter.png"),
                *sys.argv[1:],
            ]
        )
    )
