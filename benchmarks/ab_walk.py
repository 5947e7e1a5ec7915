"""Interleaved A/B of the default walk across two checkouts: is a change slower?

    python benchmarks/ab_walk.py --before DIR [--after DIR] [--compiled-before DIR
        --compiled-after DIR] [--rounds N] [--seconds S] [--json FILE]

DIR is a source tree (a ``git worktree`` of the commit before, say) or a compiled build
(``python benchmarks/build_compiled.py DIR`` run in that tree). Each round runs every variant
once, in its own process with ``PYTHONPATH=DIR``, so that a noisy neighbour slows every variant
alike; it prints the CPU seconds of the walk (median and best over the rounds) and the ratio
after/before, and writes them as JSON. The walk is ``RobotSim`` on virtual time, seed 0.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

#: one walk in a fresh process: its CPU seconds, distance, and which hexotica ran it
CODE = r"""
import json, sys, time
from hexotica.control import description
from hexotica.runtime import run_virtual
try:
    from hexotica.node.batch_walk import RobotSim, WalkConfig
except ImportError:  # a tree from before the batch walk had a module of its own
    from hexotica.node.simulation import RobotSim, WalkConfig
import hexotica
seconds = float(sys.argv[1])
t0 = time.process_time()
r = run_virtual(RobotSim(description.load(), WalkConfig(seconds=seconds)).run())
cpu = time.process_time() - t0
print(json.dumps({"cpu": cpu, "distance_m": r.summary()["distance_m"], "failure": r.failure,
                  "package": hexotica.__file__}))
"""


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--before", type=Path, required=True, help="the tree before the change")
    p.add_argument("--after", type=Path, default=Path(__file__).resolve().parent.parent,
                   help="the tree after (default: this one)")
    p.add_argument("--compiled-before", type=Path, help="a compiled build of the tree before")
    p.add_argument("--compiled-after", type=Path, help="a compiled build of the tree after")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per walk")
    p.add_argument("--json", type=Path, default=Path("ab-walk.json"))
    args = p.parse_args()
    if (args.compiled_before is None) != (args.compiled_after is None):
        p.error("--compiled-before and --compiled-after go together")
    variants = {"before pure": args.before, "after pure": args.after}
    if args.compiled_before is not None:
        variants |= {"before compiled": args.compiled_before,
                     "after compiled": args.compiled_after}
    for name, path in variants.items():
        if not (path / "hexotica" / "__init__.py").exists():
            p.error(f"{name}: {path} holds no hexotica package")
    cpu: dict[str, list[float]] = {name: [] for name in variants}
    last: dict[str, dict[str, object]] = {}
    for k in range(args.rounds):
        for name, path in variants.items():
            env = dict(os.environ, PYTHONPATH=str(path.resolve()))
            done = subprocess.run([sys.executable, "-c", CODE, str(args.seconds)], env=env,
                                  capture_output=True, text=True, cwd="/", check=False)
            if done.returncode != 0:
                print(f"{name}: the walk failed:\n{done.stderr}", file=sys.stderr)
                return 1
            last[name] = json.loads(done.stdout.strip().splitlines()[-1])
            cpu[name].append(float(last[name]["cpu"]))  # type: ignore[arg-type]
        print(f"round {k + 1}/{args.rounds} done", file=sys.stderr, flush=True)
    print(f"{'variant':16} {'median CPU s':>12} {'best':>7} {'x real (best)':>13}  distance m")
    for name, xs in cpu.items():
        print(f"{name:16} {statistics.median(xs):12.3f} {min(xs):7.3f} "
              f"{args.seconds / min(xs):13.1f}  {last[name]['distance_m']}")
    ratios = {}
    for kind in ("pure", "compiled"):
        if f"before {kind}" in cpu:
            ratios[kind] = (statistics.median(cpu[f"after {kind}"])
                            / statistics.median(cpu[f"before {kind}"]))
            print(f"{kind}: after / before, median CPU = {ratios[kind]:.3f}")
    args.json.write_text(json.dumps({
        "seconds": args.seconds, "rounds": args.rounds,
        "variants": {name: {"path": str(variants[name]), "cpu_s": xs, **last[name]}
                     for name, xs in cpu.items()},
        "after_over_before": ratios}, indent=1))
    print(f"json: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
