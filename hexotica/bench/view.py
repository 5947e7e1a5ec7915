"""``hexotica bench view``: what the live view costs the walking robot, with a real browser.

Theory of operation
-------------------
One simulated robot walks (driving 5 cm/s forward while turning 0.1 rad/s) on virtual time
(hexotica.runtime.run_virtual), in this process, with a headless Chromium beside it. The run is
cut into slices of simulated time, alternately *without* the view (no server at all) and *with*
it (a :class:`~hexotica.view.ViewServer` on loopback and the browser's tab showing the page,
connected and drawing). The slices interleave, so both kinds share the machine's stalls. For
each slice it measures this process's CPU time (every thread) per simulated second, and
simulated seconds per wall second; the headline is the ratio with / without of each. Virtual
time, because there the robot does the same work per simulated second whatever else wants the
CPU: in real time a starved robot skips ticks (and so spends less CPU), and the precise loop's
wait spins for as long as the OS lets it, which is what a competing browser changes. The view's
work per simulated second is the same on both clocks: it sends at most 25 frames a second of
the loop's time. The browser's own CPU (its processes, from /proc) is reported beside it: not
the robot's process, but the same machine. Each "with" slice starts timing once the page has
drawn a frame.

Also, for scale: the cost of encoding one frame (the server does it once per frame for every
page), measured on the robot's own snapshots, and the frame's size.

``--screenshot FILE`` then opens the page for a last, unmeasured stretch of the walk and saves
it as PNG (docs/view.png).

Then the line's health in real time (``--realtime-seconds``, 20 by default; 0 skips it): the
same walk on the precise loop, once without the view and once with it and the page drawing, and
for each the bus master's timeouts and retries and the simulated line's collisions. That is
what a page costs the robot in real time, where a starved loop answers late (virtual time
cannot show it: there every reply is on time whatever the CPU does).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path
from typing import Any

from hexotica.cli.options import check_output, write_output

#: the walk the view watches
DRIVE = (0.05, 0.0, 0.1)
#: seconds of walk shown before the screenshot is taken
SHOWCASE = 14.0
#: the master's reply allowance (s)
MARGIN = 0.5
#: simulated seconds the browser may take to start, load a page, answer a call
BROWSER_TIMEOUT = 600.0


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--slices", type=int, default=6,
                        help="slices, alternately without and with the view (default 6)")
    parser.add_argument("--slice-seconds", type=float, default=4.0, metavar="S",
                        help="simulated seconds per slice (default 4)")
    parser.add_argument("--json", type=Path, default=Path("bench-view.json"), metavar="FILE",
                        help="where to write the results (default ./bench-view.json)")
    parser.add_argument("--screenshot", type=Path, metavar="FILE",
                        help="then show the page for a while and save it as PNG")
    parser.add_argument("--realtime-seconds", type=float, default=20.0, metavar="S",
                        help="then walk S s in real time without and with a page: timeouts, "
                        "retries, collisions (default 20; 0: skip)")


def _tree_cpu(root: int) -> float:
    """CPU seconds (user + system) of process ``root`` and its descendants, from /proc."""
    tick = os.sysconf("SC_CLK_TCK")
    parents: dict[int, int] = {}
    cpu: dict[int, float] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        pid = int(entry)
        parents[pid] = int(fields[1])
        cpu[pid] = (int(fields[11]) + int(fields[12])) / tick
    total = 0.0
    for pid in cpu:
        p = pid
        while p > 1 and p != root:
            p = parents.get(p, 0)
        if p == root:
            total += cpu[pid]
    return total


async def _measure(slices: int, seconds: float, screenshot: Path | None) -> dict[str, Any]:
    import hexotica
    from hexotica.bench.chromium import Chromium
    from hexotica.view import ViewServer
    from hexotica.view.frames import Framer

    rows: list[dict[str, Any]] = []
    # on virtual time the browser is started, and waited for, while the robot runs: a wait
    # for it alone would jump the clock to its deadline (timeouts are of simulated time)
    async with hexotica.simulated_robot(seed=0, margin=MARGIN) as robot, \
            Chromium(timeout=BROWSER_TIMEOUT) as browser:
        await robot.drive(*DRIVE)
        await robot.wait(seconds=1.0)  # walking before the first slice
        tab = await browser.tab("about:blank")
        assert browser.pid is not None
        for k in range(slices):
            with_view = k % 2 == 1
            frames = 0
            if with_view:
                async with ViewServer(robot, "127.0.0.1", 0) as view:
                    await tab.goto(view.url, seconds=BROWSER_TIMEOUT)
                    await tab.wait_for("window.hexoticaView && window.hexoticaView.frames > 0",
                                       seconds=BROWSER_TIMEOUT)
                    before = view.frames
                    row = await _slice(robot, seconds, browser.pid)
                    frames = view.frames - before
                await tab.goto("about:blank", seconds=BROWSER_TIMEOUT)
            else:
                row = await _slice(robot, seconds, browser.pid)
            rows.append({"slice": k, "view": with_view, "frames": frames, **row})
        if screenshot is not None:  # not measured: a page open long enough to show a track
            async with ViewServer(robot, "127.0.0.1", 0) as view:
                await tab.goto(view.url, seconds=BROWSER_TIMEOUT)
                await robot.wait(seconds=SHOWCASE)
                await tab.screenshot(screenshot)
        # one frame's encoding, on the robot's own snapshots
        framer = Framer(robot.desc)
        t0 = time.perf_counter()
        snaps = [robot.snapshot() for _ in range(50)]
        snapshot_s = (time.perf_counter() - t0) / len(snaps)
        t0 = time.perf_counter()
        sizes = [len(json.dumps(framer.frame(s), separators=(",", ":"))) for s in snaps]
        encode_s = (time.perf_counter() - t0) / len(snaps)
        failure = None if robot.failure is None else str(robot.failure)

    def per_sim(view: bool, key: str) -> float:
        return float(statistics.median(r[key] / r["sim_s"] for r in rows if r["view"] is view))

    without, with_ = per_sim(False, "cpu_s"), per_sim(True, "cpu_s")
    return {
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "load_avg_1min": os.getloadavg()[0],
        "drive": DRIVE,
        "slices": rows,
        "cpu_per_sim_s_without": without,
        "cpu_per_sim_s_with": with_,
        "ratio_with_over_without": with_ / without,
        "browser_cpu_per_sim_s": per_sim(True, "browser_cpu_s"),
        "sim_per_wall_without": statistics.median(
            r["sim_s"] / r["wall_s"] for r in rows if not r["view"]),
        "sim_per_wall_with": statistics.median(
            r["sim_s"] / r["wall_s"] for r in rows if r["view"]),
        "speed_ratio_with_over_without": statistics.median(
            r["sim_s"] / r["wall_s"] for r in rows if r["view"]) / statistics.median(
            r["sim_s"] / r["wall_s"] for r in rows if not r["view"]),
        # what a telemetry feed costs the robot: one snapshot per gait tick (50 Hz), made
        # only while someone listens
        "snapshot_us": snapshot_s * 1e6,
        "frame_encode_us": encode_s * 1e6,
        "frame_bytes": statistics.median(sizes),
        "robot_failure": failure,
    }


async def _slice(robot: Any, seconds: float, browser_pid: int) -> dict[str, float]:
    sim0, wall0, cpu0 = robot.now, time.perf_counter(), time.process_time()
    b0 = _tree_cpu(browser_pid)
    await robot.wait(seconds=seconds)
    return {"sim_s": robot.now - sim0, "wall_s": time.perf_counter() - wall0,
            "cpu_s": time.process_time() - cpu0, "browser_cpu_s": _tree_cpu(browser_pid) - b0}


async def _realtime(seconds: float, with_page: bool) -> dict[str, Any]:
    """The walk in real time for ``seconds`` (the simulated robot's real-clock margin), with or
    without the view and a page drawing it: the line's figures."""
    import contextlib

    import hexotica
    from hexotica.bench.chromium import Chromium
    from hexotica.view import ViewServer

    async with contextlib.AsyncExitStack() as stack:
        browser = await stack.enter_async_context(Chromium()) if with_page else None
        robot = await stack.enter_async_context(hexotica.simulated_robot(seed=0))
        if browser is not None:
            view = await stack.enter_async_context(ViewServer(robot, "127.0.0.1", 0))
            tab = await browser.tab(view.url)
            await tab.wait_for("window.hexoticaView && window.hexoticaView.frames > 0")
        st, sim = robot.master_stats, robot.sim
        assert sim is not None
        before = (st.requests, st.timeouts, st.retries, sim.bus.stats.collisions)
        failure = None
        await robot.drive(*DRIVE)
        try:
            await robot.wait(seconds=seconds)
        except hexotica.RobotFailed as exc:
            failure = str(exc)
        now = (st.requests, st.timeouts, st.retries, sim.bus.stats.collisions)
        requests, timeouts, retries, collisions = (b - a for a, b in zip(before, now,
                                                                         strict=True))
        return {"page": with_page, "seconds": seconds, "requests": requests,
                "timeouts": timeouts, "retries": retries, "collisions": collisions,
                "failure": failure}


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from hexotica.bench.chromium import find_chromium
    from hexotica.cli import UsageError
    from hexotica.errors import HexoticaError
    from hexotica.runtime import run_virtual

    check_output(args.json, "--json")
    check_output(args.screenshot, "--screenshot")
    if args.slices < 2:
        raise UsageError(f"--slices must be at least 2, got {args.slices}")
    if not 0.5 <= args.slice_seconds <= 600:
        raise UsageError(f"--slice-seconds must be 0.5..600, got {args.slice_seconds}")
    if not 0 <= args.realtime_seconds <= 600:
        raise UsageError(f"--realtime-seconds must be 0..600, got {args.realtime_seconds}")
    if find_chromium() is None:
        raise HexoticaError("bench view needs chromium (apt-get install chromium)")
    res = run_virtual(_measure(args.slices, args.slice_seconds, args.screenshot))
    table = Table(title="live view: this process's CPU per simulated second (virtual time)")
    for col in ("slice", "view", "sim s", "wall s", "CPU s", "CPU / sim s", "frames",
                "browser CPU s"):
        table.add_column(col, justify="right")
    for r in res["slices"]:
        table.add_row(str(r["slice"]), "with" if r["view"] else "without", f"{r['sim_s']:.2f}",
                      f"{r['wall_s']:.2f}", f"{r['cpu_s']:.3f}", f"{r['cpu_s'] / r['sim_s']:.3f}",
                      str(r["frames"]), f"{r['browser_cpu_s']:.2f}")
    console = Console()
    console.print(table)
    console.print(
        f"CPU per simulated second: {res['cpu_per_sim_s_without']:.3f} s without the view, "
        f"{res['cpu_per_sim_s_with']:.3f} s with it and a page drawing: "
        f"[bold]{res['ratio_with_over_without']:.2f}x[/bold] (medians); simulated seconds per "
        f"wall second {res['sim_per_wall_without']:.2f} without, {res['sim_per_wall_with']:.2f} "
        f"with ({res['speed_ratio_with_over_without']:.2f}x); the browser used "
        f"{res['browser_cpu_per_sim_s']:.3f} s more per simulated second; the robot makes a "
        f"snapshot (50 a second while a feed listens) in {res['snapshot_us']:.0f} us; one "
        f"frame encodes in {res['frame_encode_us']:.0f} us, {res['frame_bytes']:.0f} bytes; "
        f"load average {res['load_avg_1min']:.1f} on {res['cpus']} CPUs")
    if res["robot_failure"]:
        console.print(f"[red]the robot failed during the run: {res['robot_failure']}")
    if args.realtime_seconds > 0:
        from hexotica.runtime import run_precise

        res["realtime"] = [run_precise(_realtime(args.realtime_seconds, page))
                           for page in (False, True)]
        for r in res["realtime"]:
            what = "with the view and a page drawing" if r["page"] else "without a page"
            console.print(
                f"real time, {r['seconds']:g} s walk {what}: {r['requests']} requests, "
                f"{r['timeouts']} timeouts, {r['retries']} retries, [bold]{r['collisions']} "
                f"collisions[/bold]" + (f"; [red]failed: {r['failure']}" if r["failure"] else ""))
    write_output(args.json, json.dumps(res, indent=2) + "\n")
    console.print(f"wrote {args.json}")
    return 0 if res["robot_failure"] is None else 1
