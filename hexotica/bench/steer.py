"""``hexotica bench steer``: how fast and how well the body answers the helm (issue 16).

For each gait, on virtual time against the simulated ground truth (``robot.sim.pose``): a grid
of command changes (forward to sideways, forward to a turn, a speed step, ``stop()`` at three
moments of a phase) with the residual travel in the old direction and the time until the body
reaches 50% and 90% of the new twist; and steady twists across the published envelope with
the steady-state error. The same measurement runs on another tree's code (``--before DIR``, e.g.
a ``git worktree`` of main: the measuring part below uses only the public API, and runs there as
a script) in the same run; a table, JSON, and ``docs/steer.png`` (commanded against measured
twist over time for a few changes, before and after).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

#: each gait's walking speed (m/s) before a change (its default stance speed)
WALK = {"tripod": 0.05, "ripple": 0.025, "wave": 0.015}
#: when the change comes (s of walking): mid-phase in all three gaits
CHANGE_AT = 5.3
SAMPLE = 0.05  # s between ground-truth samples
WINDOW = 4  # samples either side for a measured twist (0.2 s each way)
STOP_AT = (0.0, 0.33, 0.66)  # shares of a phase


def _changes(v: float) -> dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]]:
    return {
        "forward->sideways": ((v, 0.0, 0.0), (0.0, 0.6 * v, 0.0)),
        "forward->turn": ((v, 0.0, 0.0), (0.0, 0.0, 2.5 * v)),
        "speed step up": ((0.5 * v, 0.0, 0.0), (v, 0.0, 0.0)),
    }


def steady_grid(gait: str) -> dict[str, tuple[float, float, float]]:
    """Steady twists across the gait's published envelope (``Robot.limits``), 90% of it."""
    from hexotica.control import description
    from hexotica.control.steer import ENVELOPE, Steering

    desc = description.load(None)
    ids = [leg for spec in desc.slaves for leg in spec.legs]
    lim = Steering(desc, ids, rate=50.0).limits(gait)
    assert lim.foot_speed <= ENVELOPE[gait]
    f = 0.9
    grid = {
        "forward": (f * lim.vx, 0.0, 0.0),
        "backwards": (-f * lim.vx, 0.0, 0.0),
        "sideways": (0.0, f * lim.vy, 0.0),
        "turn in place": (0.0, 0.0, f * lim.wz),
        "arc": (0.5 * lim.vx, 0.0, 0.45 * lim.wz),
    }
    return {name: (round(a, 4), round(b, 4), round(c, 4)) for name, (a, b, c) in grid.items()}


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _twists(samples: list[tuple[float, float, float, float]]) -> list[tuple[float, ...]]:
    """(t, vx, vy, wz) in the body frame from poses (t, x, y, heading), over +-WINDOW."""
    out: list[tuple[float, ...]] = []
    for k in range(WINDOW, len(samples) - WINDOW):
        a, b = samples[k - WINDOW], samples[k + WINDOW]
        dt = b[0] - a[0]
        dh = _wrap(b[3] - a[3])
        mid = a[3] + dh / 2
        dx, dy = b[1] - a[1], b[2] - a[2]
        c, s = math.cos(mid), math.sin(mid)
        out.append((samples[k][0], (c * dx + s * dy) / dt, (-s * dx + c * dy) / dt, dh / dt))
    return out


async def _record(robot: Any, seconds: float, t0: float,
                  out: list[tuple[float, float, float, float]]) -> None:
    for _ in range(round(seconds / SAMPLE)):
        await robot.wait(seconds=SAMPLE)
        p = robot.sim.pose
        out.append((robot.now - t0, p.x, p.y, p.heading))


def _run(body: Any) -> Any:
    import hexotica
    from hexotica.runtime import run_virtual

    async def main() -> Any:
        async with hexotica.simulated_robot(seed=0) as robot:
            return await body(robot)

    return run_virtual(main())


def measure_change(gait: str, old: tuple[float, float, float],
                   new: tuple[float, float, float]) -> dict[str, Any]:
    async def body(robot: Any) -> dict[str, Any]:
        if gait != "tripod":
            await robot.change_gait(gait)
        await robot.drive(*old)
        await robot.wait(seconds=CHANGE_AT - 0.5)
        t0 = robot.now + 0.5
        poses: list[tuple[float, float, float, float]] = []
        await _record(robot, 0.5, t0, poses)
        await robot.drive(*new)
        await _record(robot, 3.0, t0, poses)
        await robot.stop()
        return {"poses": poses}

    poses = _run(body)["poses"]
    k0 = next(k for k, p in enumerate(poses) if p[0] >= -1e-9)
    p0 = poses[k0]
    h0 = p0[3]
    od = math.hypot(old[0], old[1])
    ux, uy = (old[0] / od, old[1] / od) if od > 0 else (1.0, 0.0)
    c, s = math.cos(h0), math.sin(h0)
    wx, wy = c * ux - s * uy, s * ux + c * uy  # the old direction in the start frame
    newdir = 1.0 if math.hypot(new[0], new[1]) > 0 and (new[0] * ux + new[1] * uy) > 0 else 0.0
    residual = max(((p[1] - p0[1]) * wx + (p[2] - p0[2]) * wy) for p in poses[k0:])
    if newdir:  # a speed step: the residual is what it went on at the old speed (none)
        residual = 0.0
    tw = _twists(poses)
    times: dict[str, float | None] = {"t50": None, "t90": None}
    norm = list(new)
    scale = [1.0, 1.0, 0.2]  # rad/s to m/s at a foot 20 cm out
    mag = math.sqrt(sum((n * k) ** 2 for n, k in zip(norm, scale, strict=True)))
    for t, *v in tw:
        if t < 0:
            continue
        along = sum(a * b * k * k for a, b, k in zip(v, norm, scale, strict=True)) / mag
        for name, share in (("t50", 0.5), ("t90", 0.9)):
            if times[name] is None and along >= share * mag:
                times[name] = round(t, 3)
    return {"residual_cm": round(100 * max(0.0, residual), 2), **times,
            "series": [(round(t, 3), *(round(x, 5) for x in v)) for t, *v in tw]}


def measure_stop(gait: str, at: float) -> dict[str, Any]:
    async def body(robot: Any) -> dict[str, Any]:
        if gait != "tripod":
            await robot.change_gait(gait)
        await robot.drive(WALK[gait], 0.0, 0.0)
        await robot.wait(seconds=5.0)
        steps = robot.steps
        while robot.steps == steps:
            await robot.wait(seconds=0.02)
        await robot.wait(seconds=at * robot.gait_object.nominal_phase)
        p0 = robot.sim.pose
        t0 = robot.now
        await robot.stop()
        took = robot.now - t0
        ground = all(robot.sim.truth().on_ground)
        await robot.wait(seconds=1.0)
        p1 = robot.sim.pose
        return {"residual_cm": round(100 * math.dist((p0.x, p0.y), (p1.x, p1.y)), 2),
                "stop_s": round(took, 3), "all_feet_down": ground}

    return _run(body)  # type: ignore[no-any-return]


def measure_steady(gait: str, twist: tuple[float, float, float]) -> dict[str, Any]:
    async def body(robot: Any) -> list[tuple[float, float, float, float]]:
        if gait != "tripod":
            await robot.change_gait(gait)
        await robot.drive(*twist)
        await robot.wait(seconds=5.0)
        t0 = robot.now
        poses: list[tuple[float, float, float, float]] = []
        await _record(robot, 8.0, t0, poses)
        return poses

    try:
        poses = _run(body)
    except ValueError as exc:
        return {"refused": str(exc)}
    turned = sum(_wrap(b[3] - a[3]) for a, b in itertools.pairwise(poses))
    a, b = poses[0], poses[-1]
    span = b[0] - a[0]
    mid = a[3] + turned / 2
    c, s = math.cos(mid), math.sin(mid)
    dx, dy = b[1] - a[1], b[2] - a[2]
    fwd, side = c * dx + s * dy, -s * dx + c * dy
    if abs(math.sin(turned / 2)) > 1e-3:
        k = (turned / 2) / math.sin(turned / 2)
        fwd, side = fwd * k, side * k
    got = (fwd / span, side / span, turned / span)
    errs = []
    for want, have in zip(twist, got, strict=True):
        if want != 0:
            errs.append(abs(have - want) / abs(want))
    return {"measured": [round(x, 4) for x in got],
            "error_pct": round(100 * max(errs), 1) if errs else None}


def measure(gaits: list[str], steady: dict[str, dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for gait in gaits:
        v = WALK[gait]
        g: dict[str, Any] = {"changes": {}, "stops": {}, "steady": {}}
        for name, (old, new) in _changes(v).items():
            g["changes"][name] = {"old": old, "new": new, **measure_change(gait, old, new)}
        for at in STOP_AT:
            g["stops"][f"{at:.2f}"] = measure_stop(gait, at)
        for name, tw in steady[gait].items():
            g["steady"][name] = {"twist": tw, **measure_steady(gait, tuple(tw))}
        out[gait] = g
    return out


# -- the benchmark -------------------------------------------------------------------------------


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--gaits", nargs="+", default=list(WALK), choices=list(WALK))
    parser.add_argument("--before", type=Path, metavar="DIR",
                        help="another tree (e.g. a git worktree of main) to measure too, as "
                             "'before', with PYTHONPATH pointed there")
    parser.add_argument("--json", type=Path, default=Path("bench-steer.json"), metavar="FILE")
    parser.add_argument("--png", type=Path, metavar="FILE",
                        help="write the picture (commanded vs measured twist) here")


def _measure_in(tree: Path | None, gaits: list[str]) -> dict[str, Any]:
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree)
    cfg = {"gaits": gaits, "steady": {g: steady_grid(g) for g in gaits}}
    proc = subprocess.run([sys.executable, __file__, "--measure", json.dumps(cfg)], env=env,
                          capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"measuring in {tree or 'this tree'} failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout)  # type: ignore[no-any-return]


def _fmt(x: Any) -> str:
    return "-" if x is None else str(x)


def table(results: dict[str, dict[str, Any]]) -> list[str]:
    runs = list(results)
    lines = [f"| gait | case | {' | '.join(f'{r}: residual cm, t50 s, t90 s' for r in runs)} |",
             "|---|---|" + "---|" * len(runs)]
    first = results[runs[0]]
    for gait in first:
        for name in first[gait]["changes"]:
            cells = []
            for r in runs:
                c = results[r][gait]["changes"][name]
                cells.append(f"{c['residual_cm']}, {_fmt(c['t50'])}, {_fmt(c['t90'])}")
            lines.append(f"| {gait} | {name} | {' | '.join(cells)} |")
        for at in first[gait]["stops"]:
            cells = [f"{results[r][gait]['stops'][at]['residual_cm']} (stop)" for r in runs]
            lines.append(f"| {gait} | stop() at {at} of a phase | {' | '.join(cells)} |")
    heads = " | ".join(f"{r}: measured, error %" for r in runs)
    lines += ["", f"| gait | steady twist | {heads} |", "|---|---|" + "---|" * len(runs)]
    for gait in first:
        for name, row in first[gait]["steady"].items():
            cells = []
            for r in runs:
                s = results[r][gait]["steady"][name]
                cells.append("refused" if "refused" in s else
                             f"{tuple(s['measured'])}, {s['error_pct']}")
            lines.append(f"| {gait} | {name} {tuple(row['twist'])} | {' | '.join(cells)} |")
    return lines


def picture(results: dict[str, dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = [("tripod", "forward->sideways", 2, "vy (m/s)"),
             ("tripod", "forward->turn", 3, "wz (rad/s)"),
             ("ripple", "forward->sideways", 2, "vy (m/s)")]
    cases = [c for c in cases if all(c[0] in r for r in results.values())]
    fig, axes = plt.subplots(len(cases), 2, figsize=(11, 2.6 * len(cases)), squeeze=False)
    colours = ("tab:red", "tab:blue", "tab:green")
    for row, (gait, name, comp, label) in zip(axes, cases, strict=True):
        any_run = next(iter(results.values()))[gait]["changes"][name]
        old, new = any_run["old"], any_run["new"]
        # series rows are (t, vx, vy, wz): the old direction (vx) left, the new one right
        for ax, c, lab in ((row[0], 1, "vx (m/s)"), (row[1], comp, label)):
            ts = [-0.5, 0.0, 0.0, 3.0]
            ax.plot(ts, [old[c - 1], old[c - 1], new[c - 1], new[c - 1]], "k--",
                    label="commanded")
            for r, colour in zip(results, colours, strict=False):
                ser = results[r][gait]["changes"][name]["series"]
                ax.plot([p[0] for p in ser], [p[c] for p in ser], color=colour,
                        label=f"measured, {r}")
            ax.set_title(f"{gait}: {name} at t = 0, {lab.split()[0]}")
            ax.set_ylabel(lab)
            ax.legend(loc="best", fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("s after the change (ground truth, 0.2 s window)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def run(args: argparse.Namespace) -> int:
    from hexotica.cli import UsageError
    from hexotica.cli.options import check_output, check_plot, write_output

    check_output(args.json, "--json")
    check_plot(args.png, "--png")
    if args.before is not None and not (args.before / "hexotica" / "__init__.py").is_file():
        raise UsageError(f"--before {args.before}: no hexotica package there")
    results: dict[str, dict[str, Any]] = {}
    if args.before is not None:
        results["before"] = _measure_in(args.before.resolve(), args.gaits)
    results["after"] = _measure_in(None, args.gaits)
    for line in table(results):
        print(line)
    slim = {r: {g: {k: ({n: {kk: vv for kk, vv in c.items() if kk != "series"}
                         for n, c in v.items()} if k == "changes" else v)
                    for k, v in gd.items()} for g, gd in res.items()}
            for r, res in results.items()}
    write_output(args.json, json.dumps(slim, indent=1) + "\n")
    print(f"json: {args.json}")
    if args.png is not None:
        write_output(args.png, lambda path: picture(results, path))
        print(f"picture: {args.png}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "--measure":
        # runs with PYTHONPATH pointed at the tree to measure: only its public API is used
        sys.path[:] = [p for p in sys.path if Path(p).resolve() != Path(__file__).resolve().parent]
        cfg = json.loads(sys.argv[2])
        print(json.dumps(measure(cfg["gaits"], cfg["steady"])))
        sys.exit(0)
    sys.exit("run it as: hexotica bench steer (or python benchmarks/steer.py)")
