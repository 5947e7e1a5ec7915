"""Thin runner: ``hexotica bench codec``, writing benchmarks/results/codec.json by default."""

import sys
from pathlib import Path

from hexotica.bench.codec import main

if __name__ == "__main__":
    out = Path(__file__).resolve().parent / "results" / "codec.json"
    sys.exit(main(["--json", str(out), *sys.argv[1:]]))  # a later --json wins
