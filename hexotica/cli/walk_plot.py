"""The picture of a walk (PNG, matplotlib's Agg backend): did the robot walk, and how.

Four panels:

- **gait diagram**: per leg, a bar for each stance (foot on the ground) and a gap for each
  swing, from what the legs reported to the master (the gait's log), over simulated time;
- **side view**: each foot's true path in its leg frame, height z against forward y, with the
  four via points; a healthy step is a closed loop, the stance along the bottom;
- **top view**: the body outline, the hips and every foot's true track in the body frame, with
  the direction of travel alpha;
- **distance**: the body distance over time, the master's odometry against the estimate from
  the simulated feet.
"""

from __future__ import annotations

import math
from pathlib import Path

from hexotica.control.description import Module, Side
from hexotica.node.batch_walk import WalkResult

_MODULE_Y = {Module.FRONT: 1.0, Module.MID: 0.0, Module.REAR: -1.0}
_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]


def _hip(name: str, length: float, width: float) -> tuple[float, float, float]:
    """Hip position (X right, Y forward) in the body frame, and the sign of the leg's x."""
    module, side = name.split()
    sx = 1.0 if side == Side.RIGHT.value else -1.0
    return sx * width / 2, _MODULE_Y[Module(module)] * length / 2, sx


def write_plot(result: WalkResult, path: str | Path) -> Path:
    """Draw the four panels of ``result`` into a PNG at ``path``; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    path = Path(path)
    names = result.names
    cfg = result.config
    fig = plt.figure(figsize=(13, 9), dpi=100)
    grid = fig.add_gridspec(2, 3, height_ratios=[1.0, 1.25], hspace=0.32, wspace=0.28)
    title = (
        f"hexotica walk: {result.gait.name}, {result.sim_seconds:.1f} s simulated, "
        f"{result.cycles} cycles, {result.distance * 100:.1f} cm "
        f"(alpha {cfg.alpha:+.2f} rad, {cfg.stance_speed:g} mm/s, seed {cfg.seed})"
    )
    fig.suptitle(title, fontsize=12)

    # -- gait diagram ---------------------------------------------------------------------
    ax = fig.add_subplot(grid[0, :])
    segments = result.gait.log.segments(result.sim_seconds)
    for row, segs in enumerate(segments):
        y = len(names) - 1 - row
        stance = [(a, b - a) for a, b, st in segs if st == "stance"]
        swing = [(a, b - a) for a, b, st in segs if st == "swing"]
        ax.broken_barh(stance, (y - 0.35, 0.7), facecolors="#333333")
        ax.broken_barh(swing, (y - 0.12, 0.24), facecolors="#9ecae1")
    ax.set_yticks(range(len(names)), list(reversed(names)))
    ax.set_xlim(0, result.sim_seconds)
    ax.set_xlabel("simulated time (s)")
    ax.set_title("gait diagram from the legs' reports: dark = stance (on the ground), "
                 "light = swing", fontsize=10)
    for t, name, _ in result.observation.errors:
        ax.axvline(t, color="red", lw=1)
        ax.text(t, len(names) - 0.4, f"error {name}", color="red", fontsize=7)

    obs = result.observation
    vias = result.desc.leg.via_points
    # -- side view --------------------------------------------------------------------------
    ax = fig.add_subplot(grid[1, 0])
    for i, name in enumerate(names):
        ys = [f[i][1] * 100 for f in obs.feet]
        zs = [f[i][2] * 100 for f in obs.feet]
        ax.plot(ys, zs, lw=0.8, color=_COLOURS[i % 6], label=name, alpha=0.8)
    adj = _turned(vias, cfg.alpha)
    ax.scatter([p[1] * 100 for p in adj], [p[2] * 100 for p in adj], color="black", zorder=3,
               s=18)
    for k, p in enumerate(adj):
        ax.annotate(str(k), (p[1] * 100, p[2] * 100), textcoords="offset points",
                    xytext=(4, 4), fontsize=9)
    ax.set_xlabel("y, forward in the leg frame (cm)")
    ax.set_ylabel("z, up (cm)")
    ax.set_title("side view: true foot paths", fontsize=10)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_aspect("equal", adjustable="datalim")

    # -- top view ---------------------------------------------------------------------------
    ax = fig.add_subplot(grid[1, 1])
    length, width = result.desc.body_length, result.desc.body_width
    ax.add_patch(Rectangle((-width / 2 * 100, -length / 2 * 100), width * 100,
                               length * 100, fill=False, lw=1.5))
    for i, name in enumerate(names):
        hx, hy, sx = _hip(name, length, width)
        xs = [(hx + sx * f[i][0]) * 100 for f in obs.feet]
        ys = [(hy + f[i][1]) * 100 for f in obs.feet]
        ax.plot(xs, ys, lw=0.8, color=_COLOURS[i % 6])
        ax.plot([hx * 100], [hy * 100], "o", color=_COLOURS[i % 6])
    a = cfg.alpha
    ax.annotate("", xy=(-math.sin(a) * 8, math.cos(a) * 8), xytext=(0, 0),
                arrowprops={"arrowstyle": "->", "lw": 2, "color": "green"})
    ax.text(-math.sin(a) * 9, math.cos(a) * 9, "alpha", color="green", fontsize=8)
    ax.set_xlabel("X, right (cm)")
    ax.set_ylabel("Y, forward (cm)")
    ax.set_title("top view: body, hips and foot tracks", fontsize=10)
    ax.set_aspect("equal", adjustable="datalim")

    # -- the body's track ------------------------------------------------------------------
    ax = fig.add_subplot(grid[1, 2])
    odo = result.poses
    ax.plot([p[1] * 100 for p in odo], [p[2] * 100 for p in odo], label="odometry (master)")
    feet = result.observation.poses
    ax.plot([p[1] * 100 for p in feet], [p[2] * 100 for p in feet], "--",
            label="from the simulated feet")
    for poses, style in ((odo, "C0"), (feet, "C1")):
        if poses:
            _, px, py, ph = poses[-1]
            ax.annotate("", xy=(px * 100 + 3 * math.cos(ph), py * 100 + 3 * math.sin(ph)),
                        xytext=(px * 100, py * 100),
                        arrowprops={"arrowstyle": "->", "lw": 1.5, "color": style})
    ax.set_xlabel("x, forward at the start (cm)")
    ax.set_ylabel("y, left at the start (cm)")
    ax.set_title(f"body track: {result.distance * 100:.1f} cm, heading "
                 f"{math.degrees(result.pose.heading):+.0f} deg", fontsize=10)
    ax.legend(fontsize=8, loc="best")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _turned(vias: tuple[tuple[float, float, float], ...], alpha: float,
            ) -> list[tuple[float, float, float]]:
    """The via points turned for ``alpha`` as a right leg turns them (leg_adj_via_pts)."""
    n = len(vias)
    ox, oy = sum(p[0] for p in vias) / n, sum(p[1] for p in vias) / n
    c, s = math.cos(alpha), math.sin(alpha)
    return [(ox + c * (x - ox) - s * (y - oy), oy + s * (x - ox) + c * (y - oy), z)
            for x, y, z in vias]
