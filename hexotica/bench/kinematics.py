"""``hexotica bench kinematics``: the per-tick cost of the leg kinematics, one leg and six.

One trajectory tick of a leg (``leg_handler``) needs the forward kinematics of the measured
angles and the joint velocities for the desired foot velocity (Jacobian, damped solve). This
measures that pair, per tick, three ways in the same run:

- ``numpy``: the reference functions of :mod:`hexotica.control.kinematics`, one leg per call;
- ``numpy-batched``: the same functions over a ``(6, 3)`` array, all six legs in one call
  (only meaningful for six legs);
- ``plain-float``: :class:`~hexotica.control.kinematics.LegKinematics`, which the controller runs.

The headline is the ratio numpy / plain-float. Inverse kinematics and the Jacobian alone are
timed too, for orientation. Postures are seeded random knee-up postures of the packaged robot.

For scale, the whole controller ticks are timed as well: ``leg_handler`` (trajectory) and
``leg_handler_pid`` (PD) of walking legs on simulated joints, the clock advanced by one period
per call. These include the plant's integration and the ADC/motor layers, so they are an upper
bound of what the controller itself costs.
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hexotica.cli.options import check_output, real, write_output
from hexotica.control import description
from hexotica.control.kinematics import (
    LegKinematics,
    damping,
    forward,
    inverse,
    jacobian,
    joint_velocities,
)

#: longest time per measurement (there are eleven)
MAX_SECONDS = 60.0


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=real(0.0, MAX_SECONDS, lo_open=True), default=0.2,
                        metavar="S", help=f"time per measurement, at most {MAX_SECONDS:g} "
                        "(default 0.2; eleven measurements)")
    parser.add_argument("--json", type=Path, default=Path("bench-kinematics.json"), metavar="FILE",
                        help="where to write the results (default ./bench-kinematics.json)")
    parser.add_argument("--seed", type=int, default=1)


def _per_call(fn: Callable[[], object], seconds: float) -> float:
    """Median over 5 rounds of the mean wall time of one call, in seconds."""
    n = 1
    while True:  # calibrate: enough calls for a round of ~seconds/5
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt > seconds / 10:
            break
        n *= 4
    n = max(1, int(n * (seconds / 5) / dt))
    rounds = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        rounds.append((time.perf_counter() - t0) / n)
    return sorted(rounds)[2]


def measure(seconds: float, seed: int) -> dict[str, Any]:
    desc = description.load()
    geom = desc.leg.geometry
    rng = random.Random(seed)
    postures = [
        np.array(inverse(geom, desc.leg.via_points[rng.randrange(4)]).q)
        + np.array([rng.uniform(-0.05, 0.05) for _ in range(3)])
        for _ in range(6)
    ]
    v = (0.05, -0.03, 0.02)
    vs = np.tile(np.array(v), (6, 1))
    fast = LegKinematics(geom)
    tuples = [tuple(float(x) for x in q) for q in postures]
    q6 = np.stack(postures)

    def np_one() -> None:
        forward(geom, postures[0])
        joint_velocities(geom, postures[0], v)

    def fast_one() -> None:
        q0, q1, q2 = tuples[0]
        fast.forward(q0, q1, q2)
        fast.joint_velocities(q0, q1, q2, v)

    def np_six() -> None:
        for q in postures:
            forward(geom, q)
            joint_velocities(geom, q, v)

    def np_batched() -> None:
        forward(geom, q6)
        jac = jacobian(geom, q6)
        lam2 = np.array([damping(abs(d)) for d in np.linalg.det(jac)])
        m = jac @ np.swapaxes(jac, -1, -2) + lam2[:, None, None] * np.eye(3)
        np.einsum("nji,nj->ni", jac, np.linalg.solve(m, vs[..., None])[..., 0])

    def fast_six() -> None:
        for q0, q1, q2 in tuples:
            fast.forward(q0, q1, q2)
            fast.joint_velocities(q0, q1, q2, v)

    traj6, pd6 = _controller_ticks(desc, 6)
    traj1, pd1 = _controller_ticks(desc, 1)
    target = desc.leg.via_points[0]
    rows = [
        ("tick, 1 leg", "numpy", _per_call(np_one, seconds)),
        ("tick, 1 leg", "plain-float", _per_call(fast_one, seconds)),
        ("tick, 6 legs", "numpy", _per_call(np_six, seconds)),
        ("tick, 6 legs", "numpy-batched", _per_call(np_batched, seconds)),
        ("tick, 6 legs", "plain-float", _per_call(fast_six, seconds)),
        ("inverse, 1 leg", "closed-form", _per_call(lambda: inverse(geom, target), seconds)),
        ("jacobian, 1 leg", "numpy", _per_call(lambda: jacobian(geom, postures[0]), seconds)),
        ("leg_handler, 1 leg", "controller+plant", _per_call(traj1, seconds)),
        ("leg_handler, 6 legs", "controller+plant", _per_call(traj6, seconds)),
        ("leg_handler_pid, 1 leg", "controller+plant", _per_call(pd1, seconds)),
        ("leg_handler_pid, 6 legs", "controller+plant", _per_call(pd6, seconds)),
    ]
    by = {(w, k): t for w, k, t in rows}
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "rows": [{"work": w, "impl": k, "us_per_call": t * 1e6} for w, k, t in rows],
        "ratio_numpy_over_plain_1leg": by[("tick, 1 leg", "numpy")]
        / by[("tick, 1 leg", "plain-float")],
        "ratio_numpy_over_plain_6legs": by[("tick, 6 legs", "numpy")]
        / by[("tick, 6 legs", "plain-float")],
        "ratio_batched_over_plain_6legs": by[("tick, 6 legs", "numpy-batched")]
        / by[("tick, 6 legs", "plain-float")],
        # CPU share of one core for six legs at the default trajectory rate
        "cpu_pct_6legs_at_100hz_plain": by[("tick, 6 legs", "plain-float")] * 100 * 100,
        # ... and for the whole controller of six legs at the default rates, plant included
        "cpu_pct_6legs_controller": (
            by[("leg_handler, 6 legs", "controller+plant")] * desc.control.trajectory_hz
            + by[("leg_handler_pid, 6 legs", "controller+plant")] * desc.control.pd_hz
        )
        * 100,
    }


def _controller_ticks(
    desc: description.RobotDescription, n: int
) -> tuple[Callable[[], None], Callable[[], None]]:
    """Steps of ``leg_handler`` and ``leg_handler_pid`` for ``n`` walking legs on a manual
    clock that each call advances by its own period (the legs keep walking throughout)."""
    from hexotica.control.leg import Leg
    from hexotica.control.simulated import simulated_backend

    now = [0.0]

    def clock() -> float:
        return now[0]

    backend, _ = simulated_backend(desc, n, clock)
    ids = description.leg_ids_for(desc, 1, n)
    legs = [Leg(i, ids[i], desc, backend, clock) for i in range(n)]
    for leg in legs:
        leg.start_stepping(100)
    dt_traj = 1.0 / desc.control.trajectory_hz
    dt_pd = 1.0 / desc.control.pd_hz

    def traj() -> None:
        now[0] += dt_traj
        for leg in legs:
            leg.trajectory_tick()

    def pd() -> None:
        now[0] += dt_pd
        for leg in legs:
            leg.pd_tick()

    return traj, pd


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    check_output(args.json, "--json")
    res = measure(args.seconds, args.seed)
    table = Table(title="leg kinematics per tick (FK + joint velocities)")
    for col in ("work", "implementation", "us per call"):
        table.add_column(col, justify="right" if col.startswith("us") else "left")
    for row in res["rows"]:
        table.add_row(row["work"], row["impl"], f"{row['us_per_call']:.2f}")
    console = Console()
    console.print(table)
    console.print(
        f"numpy / plain-float: {res['ratio_numpy_over_plain_1leg']:.1f}x (1 leg), "
        f"{res['ratio_numpy_over_plain_6legs']:.1f}x (6 legs); "
        f"batched numpy / plain-float (6 legs): {res['ratio_batched_over_plain_6legs']:.1f}x; "
        f"6 legs' kinematics at 100 Hz cost {res['cpu_pct_6legs_at_100hz_plain']:.2f}% of a "
        f"core; 6 legs' whole controller at 100 Hz + 1 kHz, plant included, "
        f"{res['cpu_pct_6legs_controller']:.1f}%"
    )
    write_output(args.json, json.dumps(res, indent=2) + "\n")
    console.print(f"wrote {args.json}")
    return 0
