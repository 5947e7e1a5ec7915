"""What taking a leg out costs the gait tick: the shifting wave's plan, before and after.

    python benchmarks/shift_plan.py [--before COMMIT] [--json FILE]

For every set of one and two lost legs of the packaged robot description, the CPU seconds of
finding the shifting wave's plan, in one run: ``before``, the search of COMMIT (default the
commit before the plans were tabulated: ``shift_order``, 24 orders x 2 mirror images x 10
nominal cycles, in the gait tick); ``after``, what ``GaitDriver.take_out`` now calls
(``plan_for``: the packaged table's plan, measured again by ``replay``); and ``greedy``, the
search a non-default geometry falls back to (every order, stopped once the walk repeats; its
cache cleared first). Prints a table, the ratio before/after, and writes JSON.
"""

from __future__ import annotations

import argparse
import importlib.util
import itertools
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from hexotica.control import body, description, shift
from hexotica.control.gait import LIFT_OFF, TOUCH_DOWN

ROOT = Path(__file__).resolve().parent.parent


def _old_module(commit: str) -> Any:
    """The shift module of ``commit``, imported under another name."""
    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:hexotica/control/shift.py"],
                          check=True, capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / "old_shift.py"
    path.write_text(text, encoding="utf-8")
    spec = importlib.util.spec_from_file_location("old_shift", path)
    assert spec is not None
    assert spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _cpu(fn: Any) -> tuple[float, Any]:
    t0 = time.process_time()
    got = fn()
    return time.process_time() - t0, got


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--before", default="8500013", help="the commit of the old search")
    p.add_argument("--json", type=Path, default=Path("shift-plan.json"))
    args = p.parse_args()
    old = _old_module(args.before)
    desc = description.load()
    ids = [leg for spec in desc.slaves for leg in spec.legs]
    names = [f"{i.module.value} {i.side.value}" for i in ids]
    centres = [body.stance_centre(desc, i)[:2] for i in ids]
    vp = desc.leg.via_points
    radius = 0.5 * math.dist(vp[TOUCH_DOWN][:2], vp[LIFT_OFF][:2])
    rows = []
    print(f"{'lost':28} {'before s':>9} {'after s':>9} {'greedy s':>9}  plan (after)")
    for lost in [*itertools.combinations(range(6), 1), *itertools.combinations(range(6), 2)]:
        keep = [i for i in range(6) if i not in lost]
        t_old, _ = _cpu(lambda keep=keep: old.shift_order(centres, keep, radius))
        shift._GREEDY.clear()
        t_new, plan = _cpu(lambda keep=keep: shift.plan_for(centres, keep, radius))
        t_greedy, _ = _cpu(lambda keep=keep: shift.greedy_plan(centres, keep, radius))
        what = "none" if plan is None else (f"{plan.how}, {plan.travel * 100:.1f} cm/cycle, "
                                            f"margin {plan.margin * 100:.2f} cm")
        label = " + ".join(names[i] for i in lost)
        print(f"{label:28} {t_old:9.3f} {t_new:9.4f} {t_greedy:9.3f}  {what}")
        rows.append({"lost": [names[i] for i in lost], "before_cpu_s": t_old,
                     "after_cpu_s": t_new, "greedy_cpu_s": t_greedy, "plan": what})
    before = sum(r["before_cpu_s"] for r in rows)
    after = sum(r["after_cpu_s"] for r in rows)
    greedy = sum(r["greedy_cpu_s"] for r in rows)
    print(f"total: before {before:.2f} s, after {after:.3f} s (before/after {before / after:.0f}x);"
          f" the greedy fallback {greedy:.2f} s (before/greedy {before / greedy:.1f}x)")
    args.json.write_text(json.dumps({"before_commit": args.before, "rows": rows,
                                     "before_total_s": before, "after_total_s": after,
                                     "greedy_total_s": greedy}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
