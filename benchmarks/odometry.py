"""Odometry against the simulated feet: forward, sideways, turn in place, an arc, gait changes.

Each run is a ``hexotica.simulated_robot`` on virtual time (seed 0); it prints a table of the
robot's odometry (from the stance strokes the master commanded) beside the pose the simulated
feet really carried the body to (REP 103: x forward, y left, heading counter-clockwise), and
writes the same as JSON (``bench-odometry.json``, or the path given as the first argument).

    python benchmarks/odometry.py [OUT.json]
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import hexotica
from hexotica.runtime import run_virtual

Step = tuple[str, object, float]
CASES: list[tuple[str, list[Step]]] = [
    ("forward: walk('tripod')", [("walk", "tripod", 10)]),
    ("sideways: drive(0, 0.03, 0)", [("drive", (0, 0.03, 0), 10)]),
    ("turn in place: drive(0, 0, 0.3)", [("drive", (0, 0, 0.3), 10)]),
    ("arc: drive(0.03, 0, 0.1)", [("drive", (0.03, 0, 0.1), 10)]),
    ("gait change: tripod 5 s, then wave 10 s", [("walk", "tripod", 5), ("gait", "wave", 10)]),
    ("the README example: tripod, sideways, ripple",
     [("walk", "tripod", 6), ("drive", (0, 0.03, 0), 0), ("gait", "ripple", 10)]),
]


async def run_case(steps: list[Step]) -> dict[str, object]:
    async with hexotica.simulated_robot(seed=0) as robot:
        for kind, arg, seconds in steps:
            if kind == "walk":
                await robot.walk(str(arg))
            elif kind == "drive":
                vx, vy, wz = arg  # type: ignore[misc]
                await robot.drive(vx, vy, wz)
            else:
                await robot.change_gait(str(arg))
            if seconds:
                await robot.wait(seconds=seconds)
        assert robot.sim is not None
        odo, feet = robot.odometry, robot.sim.pose
        return {"seconds": round(robot.now, 3), "gait": robot.gait,
                "odometry": [odo.x, odo.y, math.degrees(odo.heading)],
                "feet": [feet.x, feet.y, math.degrees(feet.heading)]}


async def main() -> list[dict[str, object]]:
    return [{"run": name, **await run_case(steps)} for name, steps in CASES]


if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "bench-odometry.json")
    rows = run_virtual(main())
    print("| run | s | odometry x, y (cm), heading (deg) | simulated feet x, y (cm), "
          "heading (deg) |")
    print("|---|---|---|---|")
    for r in rows:
        o, f = r["odometry"], r["feet"]
        print(f"| {r['run']} | {r['seconds']:.1f} | {o[0] * 100:+.1f}, {o[1] * 100:+.1f}, "  # type: ignore[index]
              f"{o[2]:+.1f} | {f[0] * 100:+.1f}, {f[1] * 100:+.1f}, {f[2]:+.1f} |")  # type: ignore[index]
    out.write_text(json.dumps(rows, indent=2) + "\n")
    print(f"written: {out}")
