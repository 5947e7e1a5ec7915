"""Build the optional compiled hexotica into a directory of its own (default build/compiled).

    python benchmarks/build_compiled.py [DIR]

copies the package and setup.py there and runs ``HEXOTICA_MYPYC=1 setup.py build_ext
--inplace`` (mypy from the ``test`` extra and a C compiler are needed). Use it with
``PYTHONPATH=DIR`` or ``hexotica bench walk --compiled DIR``. To install the compiled build
instead: ``HEXOTICA_MYPYC=1 pip install --no-build-isolation .`` (setup.py says more).
"""

import sys
from pathlib import Path

from hexotica.bench.walk import build_compiled

if __name__ == "__main__":
    root = Path(__file__).resolve().parent.parent
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else root / "build" / "compiled"
    build_compiled(root, target)
    print(f"compiled build: {target} (PYTHONPATH={target})")
