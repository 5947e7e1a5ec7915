"""A command change at every moment of a gait phase: how many meet issue 16's goals?

    python benchmarks/steer_sweep.py [--before DIR] [--gait G] [--points N] [--step S]
        [--json FILE]

For ``N`` change times ``5.0 + k * S`` s into a walk forward at the gait's default speed (seed
0, virtual time, the simulated ground truth), each of forward->sideways, ->turn, ->backwards
(the changes of tests/node/test_steer.py): the most travel in the old direction after the
change (goal: at most 1 cm) and the share of the new twist's distance (or angle) covered within
1 s (goal: at least half). ``--before DIR`` measures another tree too (``PYTHONPATH=DIR``, in a
process of its own; only the public API is used, so a tree from before runs it as well). Prints
the cases that miss a goal and a summary per tree; writes every case as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

WALK = {"tripod": 0.05, "ripple": 0.025, "wave": 0.015}
NEW = {"sideways": (0.0, 0.6, 0.0), "turn": (0.0, 0.0, 2.5), "backwards": (-1.0, 0.0, 0.0)}


def _case(gait: str, at: float, change: str) -> tuple[float, float]:
    import hexotica
    from hexotica.runtime import run_virtual

    v = WALK[gait]
    new = tuple(k * v for k in NEW[change])

    async def main() -> tuple[float, float]:
        async with hexotica.simulated_robot(seed=0) as robot:
            if gait != "tripod":
                await robot.change_gait(gait)
            await robot.drive(v, 0.0, 0.0)
            await robot.wait(seconds=at)
            p0 = robot.sim.pose
            c, s = math.cos(p0.heading), math.sin(p0.heading)
            await robot.drive(*new)
            worst = 0.0
            for _ in range(50):
                await robot.wait(seconds=0.02)
                p = robot.sim.pose
                worst = max(worst, (p.x - p0.x) * c + (p.y - p0.y) * s)
            p = robot.sim.pose
            fwd = (p.x - p0.x) * c + (p.y - p0.y) * s
            side = -(p.x - p0.x) * s + (p.y - p0.y) * c
            turned = (p.heading - p0.heading + math.pi) % math.tau - math.pi
            if change == "turn":
                return worst, turned / new[2]
            return worst, (side if change == "sideways" else -fwd) / math.hypot(new[0], new[1])

    return run_virtual(main())  # type: ignore[no-any-return]


def _measure(gait: str, points: int, step: float) -> list[dict[str, Any]]:
    rows = []
    for k in range(points):
        at = round(5.0 + step * k, 3)
        for change in NEW:
            resid, share = _case(gait, at, change)
            rows.append({"at_s": at, "change": change, "residual_m": round(resid, 5),
                         "share": round(share, 3)})
    return rows


def _run_in(tree: Path | None, args: argparse.Namespace) -> list[dict[str, Any]]:
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree)
    proc = subprocess.run([sys.executable, __file__, "--measure", "--gait", args.gait,
                           "--points", str(args.points), "--step", str(args.step)],
                          env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"measuring in {tree or 'this tree'} failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout)  # type: ignore[no-any-return]


def _missed(r: dict[str, Any]) -> bool:
    return bool(r["residual_m"] > 0.01 or r["share"] < 0.5)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--before", type=Path, help="another tree to measure too")
    p.add_argument("--gait", default="tripod", choices=list(WALK))
    p.add_argument("--points", type=int, default=40)
    p.add_argument("--step", type=float, default=0.03, help="s between change times")
    p.add_argument("--json", type=Path,
                   default=Path(__file__).resolve().parent / "results" / "steer-sweep.json")
    p.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.measure:
        print(json.dumps(_measure(args.gait, args.points, args.step)))
        return 0
    runs = {"after": _run_in(None, args)}
    if args.before is not None:
        runs = {"before": _run_in(args.before, args), **runs}
    for name, rows in runs.items():
        bad = [r for r in rows if _missed(r)]
        print(f"{name}: {len(bad)} of {len(rows)} changes miss a goal; worst residual "
              f"{max(r['residual_m'] for r in rows) * 100:.2f} cm, least share "
              f"{min(r['share'] for r in rows):.2f}")
        for r in bad:
            print(f"  {r['at_s']:5.2f} s {r['change']:<9} residual {r['residual_m'] * 100:5.2f} cm"
                  f"  share {r['share']:5.2f}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"gait": args.gait, "points": args.points,
                                     "step_s": args.step, **runs}, indent=1) + "\n")
    print(f"json: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
