"""Thin runner: ``hexotica bench codec``, writing benchmarks/results/codec.json by default."""

import sys
from pathlib import Path

from hexotica.bench.codec import main

if __name__ == "__main__":
    args = sys.argv[1:] or ["--json", str(Path(__file__).parent / "results" / "codec.json")]
    sys.exit(main(args))
