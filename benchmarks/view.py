"""Thin runner: ``hexotica bench view``, writing benchmarks/results/view.json and the README's
screenshot docs/view.png."""

import sys
from pathlib import Path

from hexotica.cli import main

if __name__ == "__main__":
    root = Path(__file__).parent
    out = root / "results" / "view.json"
    shot = root.parent / "docs" / "view.png"
    sys.exit(main(["bench", "view", "--json", str(out), "--screenshot", str(shot), *sys.argv[1:]]))
