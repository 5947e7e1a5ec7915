"""Thin runner: ``hexotica bench record``, writing benchmarks/results/record.json."""

import sys
from pathlib import Path

from hexotica.cli import main

if __name__ == "__main__":
    out = Path(__file__).parent / "results" / "record.json"
    sys.exit(main(["bench", "record", "--json", str(out), *sys.argv[1:]]))
