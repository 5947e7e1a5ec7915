"""``hexotica bench walk``: how fast the whole simulated robot walks, pure and compiled.

The default walk (``hexotica walk``: tripod, 10 simulated seconds, seed 0, virtual time) runs
in fresh processes, one variant after the other and round after round, so that every variant
sees the same machine:

- ``reference``: the unmodified path where one is kept: the old joint plant
  (:class:`~hexotica.devices.sim_joint_reference.ReferenceJoint` behind
  :class:`~hexotica.devices.sim_joint_reference.ReferenceBackend`), one asyncio ``TimerHandle``
  per periodic tick (``VirtualEventLoop.fast_ticks`` off), the slaves and the master
  reading their drops in a task (``SlaveNode.callback_reads``, ``BusMaster.callback_reads``
  off) and asyncio's own loop iteration (``VirtualEventLoop.fast_iterations`` off);
- ``+plant``: the fast joint plant, the rest as in ``reference``;
- ``+ticks``: and the periodic ticks from the virtual loop's own tick heap;
- ``+callbacks``: and callback-driven slaves and master;
- ``pure``: and the loop's iteration from its loop core (asyncio's, step for step): everything
  this build does, in pure Python;
- ``compiled``: ``pure`` with the hot leaf modules compiled by mypyc (setup.py's
  ``HEXOTICA_MYPYC``), from a build directory (``--compiled DIR``; ``--build`` makes it);
- ``physics``: ``pure`` with the joints in a MuJoCo world (``--physics mujoco``: one
  ``mj_step`` per simulated millisecond, a free body on a floor), when the physics extra is
  installed; its ratio to ``pure`` in the same round is what the physics costs.

Per variant: x real time (the walk's own ``sim_seconds / wall_seconds``, best and median of the
rounds), the same on CPU time, microseconds of wall per simulated PD tick (all the robot's work
for one millisecond of simulated time), the cost of one slave's PD step alone, and the speed-up
over ``reference``: per round, the reference's seconds over the variant's (the two ran back to
back), the median of the rounds, on wall and on CPU time. Each walk is reduced
to a digest (SHA-256 of its summary and every observed foot position, bit for bit), and the
checks compare them: every run of a variant gives the same walk; the fast plant walks
bit-identically to the reference plant; callback nodes and the loop core each walk
bit-identically to what they replace; the compiled build walks bit-identically to the pure
one. The periodic-tick fast path orders ties explicitly (docs/runtime.md), which is a different
(equally deterministic) interleaving from asyncio's heap, so ``+ticks`` has a digest of its own.

A profile (cProfile, pure build) attributes a simulated second's wall time to the layers, and
the cost of the ``WalkResult`` repr is measured (it used to run to hundreds of KB).
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import dataclasses
import hashlib
import importlib.util
import json
import os
import platform
import pstats
import shutil
import statistics
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from hexotica.cli import UsageError
from hexotica.cli.options import check_output, integer, real, write_output

#: the variants, in the order they run and print:
#: (name, plant, tick heap, callback slaves and master, loop core iteration)
Variant = tuple[str, str, bool, bool, bool]
VARIANTS: list[Variant] = [
    ("reference", "reference", False, False, False),
    ("+plant", "fast", False, False, False),
    ("+ticks", "fast", True, False, False),
    ("+callbacks", "fast", True, True, False),
    ("pure", "fast", True, True, True),
    ("compiled", "fast", True, True, True),
    ("physics", "mujoco", True, True, True),
]

#: module path fragments -> the layer a profile line is counted in (first match wins)
LAYERS: list[tuple[str, str]] = [
    ("hexotica/devices/sim_joint", "joint plant"),
    ("hexotica/devices/physics", "joint plant"),
    ("hexotica/devices/adc", "joint plant"),
    ("hexotica/devices/motor", "joint plant"),
    ("hexotica/devices/sim_backend", "joint plant"),
    ("hexotica/devices/backend", "joint plant"),
    ("hexotica/control/leg.py", "leg controller"),
    ("hexotica/control/kinematics", "leg controller"),
    ("hexotica/control/monitors", "leg controller"),
    ("hexotica/control/latch", "leg controller"),
    ("hexotica/control/handlers", "leg controller"),
    ("hexotica/runtime/", "fixed-rate tasks, virtual loop"),
    ("hexotica/devices/simbus", "simulated bus"),
    ("hexotica/devices/streams", "simulated bus"),
    ("hexotica/devices/bus_faults", "simulated bus"),
    ("hexotica/proto/", "protocol codec"),
    ("hexotica/node/slave", "slave nodes"),
    ("hexotica/node/bus_master", "bus master"),
    ("hexotica/control/", "gait, LegInfo, observer"),
    ("hexotica/node/", "gait, LegInfo, observer"),
    ("asyncio", "asyncio"),
    ("selectors", "asyncio"),
    ("{method 'run' of '_contextvars", "asyncio"),
]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=real(0, 3600, lo_open=True), default=10.0,
                        metavar="S", help="simulated seconds per walk (default 10)")
    parser.add_argument("--runs", type=integer(1, 50), default=3, metavar="N",
                        help="rounds over the variants (default 3)")
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="walk seed (0)")
    parser.add_argument("--compiled", type=Path, metavar="DIR",
                        help="a compiled build directory (default: build/compiled of the "
                        "source tree, when it exists)")
    parser.add_argument("--build", action="store_true",
                        help="(re)build the compiled directory first (needs mypy, a C compiler "
                        "and the source tree)")
    parser.add_argument("--profile-seconds", type=real(0, 3600), default=3.0, metavar="S",
                        help="simulated seconds of the profiled walk (0: no profile; default 3)")
    parser.add_argument("--json", type=Path, default=Path("bench-walk.json"), metavar="FILE",
                        help="where to write the results (default ./bench-walk.json)")


def run(args: argparse.Namespace) -> int:
    check_output(args.json, "--json")
    source = source_root()
    # absolute: the children run with it as their working directory and their PYTHONPATH (a
    # relative one named a directory inside itself, and the "compiled" child imported whatever
    # hexotica the interpreter had installed)
    compiled_dir: Path | None = None if args.compiled is None else args.compiled.resolve()
    if compiled_dir is None and source is not None:
        compiled_dir = source / "build" / "compiled"
    if args.build:
        if source is None:
            raise UsageError("--build needs the source tree (setup.py beside hexotica/)")
        assert compiled_dir is not None
        print(f"building the compiled modules into {compiled_dir} ...", flush=True)
        build_compiled(source, compiled_dir)
    pure_dir = package_parent()
    if is_compiled(pure_dir):
        raise UsageError("this hexotica is the compiled build; run the benchmark from a pure "
                         "install and pass the compiled build with --compiled")
    have_compiled = compiled_dir is not None and is_compiled(compiled_dir)
    if args.compiled is not None and not have_compiled:
        raise UsageError(f"--compiled {args.compiled}: no compiled hexotica there "
                         "(build it with --build or benchmarks/build_compiled.py)")
    have_physics = importlib.util.find_spec("mujoco") is not None
    variants = [v for v in VARIANTS if (v[0] != "compiled" or have_compiled)
                and (v[0] != "physics" or have_physics)]
    rows: dict[str, list[dict[str, Any]]] = {v[0]: [] for v in variants}
    for _ in range(args.runs):
        for name, plant, ticks, callbacks, core in variants:
            where = compiled_dir if name == "compiled" else pure_dir
            assert where is not None
            rows[name].append(_child(where, {
                "plant": plant, "ticks": ticks, "callbacks": callbacks, "loop_core": core,
                "seconds": args.seconds, "seed": args.seed, "profile": False,
            }))
    profile = None
    if args.profile_seconds > 0:
        profile = _child(pure_dir, {
            "plant": "fast", "ticks": True, "callbacks": True, "loop_core": True,
            "seconds": args.profile_seconds, "seed": args.seed, "profile": True,
        })
    doc = _report(args, variants, rows, profile, compiled_dir if have_compiled else None)
    _print(doc)
    write_output(args.json, json.dumps(doc, indent=2) + "\n")
    print(f"results: {args.json}")
    failed = [c["check"] for c in doc["checks"] if c["ok"] is False]
    if failed:
        print("hexotica: bench walk: check failed: " + "; ".join(failed), file=sys.stderr)
        return 1
    return 0


# -- the builds -------------------------------------------------------------------------------


def package_parent() -> Path:
    """The directory holding the running ``hexotica`` package."""
    import hexotica

    return Path(hexotica.__file__).resolve().parent.parent


def source_root() -> Path | None:
    """The source tree (setup.py beside the package), if this hexotica runs from one."""
    root = package_parent()
    return root if (root / "setup.py").is_file() else None


def is_compiled(root: Path) -> bool:
    """Whether ``root/hexotica`` holds the compiled joint plant (a mypyc extension)."""
    return any((root / "hexotica" / "devices").glob("sim_joint.*.so")) or any(
        (root / "hexotica" / "devices").glob("sim_joint.*.pyd"))


def build_compiled(source: Path, target: Path) -> None:
    """Copy the package and setup.py into ``target`` and compile there in place
    (``HEXOTICA_MYPYC=1 setup.py build_ext --inplace``); the source tree is left as it is."""
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    shutil.copytree(source / "hexotica", target / "hexotica",
                    ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.pyd"))
    for name in ("setup.py", "pyproject.toml", "README.md"):
        shutil.copy2(source / name, target / name)
    env = {**os.environ, "HEXOTICA_MYPYC": "1"}
    proc = subprocess.run([sys.executable, "setup.py", "build_ext", "--inplace"], cwd=target,
                          env=env, capture_output=True, text=True, check=False)
    (target / "build.log").write_text(proc.stdout + proc.stderr)
    if proc.returncode != 0 or not is_compiled(target):
        raise RuntimeError(f"the compiled build failed; see {target / 'build.log'}")


def _child(root: Path, cfg: dict[str, Any]) -> dict[str, Any]:
    # -P and cwd: the child imports hexotica from `root`, never from the current directory
    env = {**os.environ, "PYTHONPATH": str(root)}
    out = subprocess.run([sys.executable, "-P", "-m", "hexotica.bench.walk", json.dumps(cfg)],
                         env=env, cwd=root, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"walk child failed ({cfg}):\n{out.stderr[-2000:]}")
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


# -- one walk (in the child process) ----------------------------------------------------------


def walk_digest(result: Any) -> str:
    """SHA-256 of a walk's summary and of every observed foot position, bit for bit."""
    h = hashlib.sha256(json.dumps(result.summary(), sort_keys=True).encode())
    for t, feet in zip(result.observation.t, result.observation.feet, strict=True):
        h.update(struct.pack("<d", t))
        for foot in feet:
            h.update(struct.pack("<3d", *foot))
    return h.hexdigest()


def child_main(cfg: dict[str, Any]) -> dict[str, Any]:
    """Walk once as ``cfg`` says; the figures as a JSON-ready dict."""
    from hexotica.control import description, simulated
    from hexotica.node.batch_walk import RobotSim, WalkConfig
    from hexotica.node.bus_master import BusMaster
    from hexotica.node.slave import SlaveNode
    from hexotica.runtime import VirtualEventLoop

    if cfg["plant"] == "reference":
        from hexotica.devices import sim_joint_reference as ref

        # the slaves' joints are built by control/simulated.py: hand it the old classes
        vars(simulated).update(SimJoint=ref.ReferenceJoint, SimBackend=ref.ReferenceBackend)
    if not cfg["callbacks"]:
        SlaveNode.callback_reads = False
        BusMaster.callback_reads = False
    desc = description.load(None)
    loop = VirtualEventLoop()
    loop.fast_ticks = bool(cfg["ticks"])
    loop.fast_iterations = bool(cfg.get("loop_core", True))
    physics = "mujoco" if cfg["plant"] == "mujoco" else None
    sim = RobotSim(desc, WalkConfig(seconds=float(cfg["seconds"]), seed=int(cfg["seed"]),
                                    physics=physics))
    prof = cProfile.Profile() if cfg["profile"] else None
    with asyncio.Runner(loop_factory=lambda: loop) as runner:
        cpu0 = time.process_time()
        if prof is not None:
            prof.enable()
        result = runner.run(sim.run())
        if prof is not None:
            prof.disable()
        cpu = time.process_time() - cpu0
    robot = getattr(sim, "robot", None)
    nodes = robot.sim.nodes if robot is not None and robot.sim is not None else []
    pd_ticks = sum(n.handlers.pd.stats.ticks for n in nodes)
    pd_exec = sum(n.handlers.pd.stats.exec_total for n in nodes)
    out: dict[str, Any] = {
        "compiled": is_compiled(package_parent()),
        "sim_seconds": result.sim_seconds,
        "wall_seconds": result.wall_seconds,
        "cpu_seconds": cpu,
        "pd_hz": desc.control.pd_hz,
        "pd_step_us": pd_exec / pd_ticks * 1e6 if pd_ticks else None,
        "digest": walk_digest(result),
        "failure": result.failure,
        "steps": result.steps,
    }
    if prof is not None:
        out["profile"] = _layers(prof, result.sim_seconds)
        t0 = time.perf_counter()
        generated = _generated_repr(result)
        t1 = time.perf_counter()
        short = repr(result)
        t2 = time.perf_counter()
        out["repr"] = {"generated_chars": len(generated), "generated_ms": (t1 - t0) * 1e3,
                       "short_chars": len(short), "short_ms": (t2 - t1) * 1e3,
                       "sim_seconds": result.sim_seconds}
    return out


def _generated_repr(obj: Any) -> str:
    """What ``@dataclass`` would have generated for ``obj``'s repr (the old WalkResult's)."""
    fields = ", ".join(f"{f.name}={getattr(obj, f.name)!r}"
                       for f in dataclasses.fields(obj) if f.repr)
    return f"{type(obj).__qualname__}({fields})"


def _layers(prof: cProfile.Profile, sim_seconds: float) -> dict[str, Any]:
    stats = pstats.Stats(prof)
    raw: dict[tuple[str, int, str], tuple[int, int, float, float, Any]] = stats.stats  # type: ignore[attr-defined]
    total = 0.0
    by_layer: dict[str, float] = {}
    for (path, _line, func), (_cc, _nc, tottime, _ct, _callers) in raw.items():
        where = path.replace("\\", "/") if path != "~" else func
        layer = next((name for frag, name in LAYERS if frag in where),
                     "C builtins (math, round, heapq, ...)" if path == "~" else "other")
        by_layer[layer] = by_layer.get(layer, 0.0) + tottime
        total += tottime
    return {
        "profiled_seconds": total,
        "sim_seconds": sim_seconds,
        "share": {k: v / total for k, v in sorted(by_layer.items(), key=lambda kv: -kv[1])},
    }


# -- the report -------------------------------------------------------------------------------


def _report(args: argparse.Namespace, variants: list[Variant],
            rows: dict[str, list[dict[str, Any]]], profile: dict[str, Any] | None,
            compiled_dir: Path | None) -> dict[str, Any]:
    table = []
    for name, plant, ticks, callbacks, core in variants:
        runs = rows[name]
        speeds = [r["sim_seconds"] / r["wall_seconds"] for r in runs]
        cpu_speeds = [r["sim_seconds"] / r["cpu_seconds"] for r in runs]
        best = min(runs, key=lambda r: r["wall_seconds"] / r["sim_seconds"])
        pd_steps = [r["pd_step_us"] for r in runs if r["pd_step_us"] is not None]
        table.append({
            "variant": name,
            "plant": plant,
            "tick_heap": ticks,
            "callback_slaves": callbacks,
            "loop_core": core,
            "compiled": runs[0]["compiled"],
            "x_real_time_best": round(max(speeds), 2),
            "x_real_time_median": round(statistics.median(speeds), 2),
            "x_real_time_cpu_best": round(max(cpu_speeds), 2),
            "us_per_sim_pd_tick": round(
                best["wall_seconds"] / (best["sim_seconds"] * best["pd_hz"]) * 1e6, 2),
            "pd_step_us_median": round(statistics.median(pd_steps), 2) if pd_steps else None,
            "digests": sorted({r["digest"][:16] for r in runs}),
            "failures": sorted({r["failure"] for r in runs if r["failure"]}),
            "runs": [round(s, 2) for s in speeds],
        })
    by = {row["variant"]: row for row in table}

    def same(a: str, b: str) -> bool | None:
        if a not in by or b not in by:
            return None
        return len(by[a]["digests"]) == 1 and by[a]["digests"] == by[b]["digests"]

    checks = [
        {"check": "every run of a variant walks the same walk (same seed)",
         "ok": all(len(row["digests"]) == 1 for row in table)},
        {"check": "fast plant = reference plant, bit for bit (reference vs +plant)",
         "ok": same("reference", "+plant")},
        {"check": "callback slaves and master = reading tasks, bit for bit (+ticks vs "
                  "+callbacks)",
         "ok": same("+ticks", "+callbacks")},
        {"check": "loop core = asyncio's iteration, bit for bit (+callbacks vs pure)",
         "ok": same("+callbacks", "pure")},
        {"check": "compiled = pure, bit for bit",
         "ok": same("pure", "compiled")},
        {"check": "every walk completed", "ok": all(not row["failures"] for row in table)},
    ]
    refs = rows["reference"]

    def ratio(name: str, key: str) -> float:
        """Median over the rounds of this variant's speed over the reference's in that round."""
        ratios: list[float] = [float(base[key]) / float(run[key])
                               for run, base in zip(rows[name], refs, strict=True)]
        return round(statistics.median(ratios), 2)

    doc: dict[str, Any] = {
        "benchmark": "walk",
        "walk": {"gait": "tripod", "seconds": args.seconds, "seed": args.seed,
                 "clock": "virtual"},
        "runs": args.runs,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "compiled_dir": str(compiled_dir) if compiled_dir else None,
        "variants": table,
        # per round, wall (and CPU) seconds of the reference over the variant's: same machine
        # state for both; the median of the rounds
        "speedup_over_reference": {name: ratio(name, "wall_seconds") for name, *_ in variants},
        "speedup_over_reference_cpu": {name: ratio(name, "cpu_seconds")
                                       for name, *_ in variants},
        "checks": checks,
        "targets": {"pure_x_real_time": 16.0, "compiled_x_real_time": 50.0,
                    "physics_x_real_time": 3.0},
    }
    if "physics" in by:
        # per round, the physical walk's wall seconds over the kinematic (pure) walk's
        doc["physics_cost_over_pure"] = round(statistics.median(
            float(p["wall_seconds"]) / float(k["wall_seconds"]) * float(k["sim_seconds"])
            / float(p["sim_seconds"]) for p, k in zip(rows["physics"], rows["pure"],
                                                      strict=True)), 2)
    if profile is not None:
        pure_best = by["pure"]["x_real_time_best"]
        ms_per_sim_s = 1e3 / pure_best
        doc["profile"] = {
            "note": "cProfile shares of one pure walk, scaled to the pure build's best "
                    "unprofiled wall time per simulated second (cProfile inflates call-heavy "
                    "code, so the split is indicative)",
            "wall_ms_per_sim_second": round(ms_per_sim_s, 2),
            "layers_ms_per_sim_second": {k: round(v * ms_per_sim_s, 2)
                                         for k, v in profile["profile"]["share"].items()},
            "share": {k: round(v, 4) for k, v in profile["profile"]["share"].items()},
        }
        doc["repr"] = profile["repr"]
    return doc


def _print(doc: dict[str, Any]) -> None:
    w = doc["walk"]
    print(f"walk benchmark: {w['gait']}, {w['seconds']:g} s simulated, seed {w['seed']}, "
          f"{doc['runs']} rounds, {doc['cpus']} CPUs, load {doc['load_average']}")
    head = (f"{'variant':<10} {'x real (best)':>13} {'median':>7} {'x cpu':>6} "
            f"{'us/sim PD tick':>15} {'PD step us':>10} {'vs ref':>7} {'(cpu)':>6}  digest")
    print(head)
    print("-" * len(head))
    for row in doc["variants"]:
        pd = row["pd_step_us_median"]
        print(f"{row['variant']:<10} {row['x_real_time_best']:>13.1f} "
              f"{row['x_real_time_median']:>7.1f} {row['x_real_time_cpu_best']:>6.1f} "
              f"{row['us_per_sim_pd_tick']:>15.1f} {'-' if pd is None else f'{pd:.1f}':>10} "
              f"{doc['speedup_over_reference'][row['variant']]:>6.2f}x "
              f"{doc['speedup_over_reference_cpu'][row['variant']]:>5.2f}x  "
              f"{','.join(row['digests'])}")
    if "physics_cost_over_pure" in doc:
        print(f"physics: a MuJoCo walk costs {doc['physics_cost_over_pure']:.2f}x the kinematic "
              f"(pure) walk's wall time per simulated second, round by round (target: "
              f"{doc['targets']['physics_x_real_time']:g}x real time)")
    if "compiled" not in doc["speedup_over_reference"]:
        print("compiled: not available (hexotica bench walk --build, or "
              "python benchmarks/build_compiled.py)")
    for c in doc["checks"]:
        mark = {True: "ok  ", False: "FAIL", None: "skip"}[c["ok"]]
        print(f"  [{mark}] {c['check']}")
    if "profile" in doc:
        p = doc["profile"]
        print(f"where a simulated second goes (pure, {p['wall_ms_per_sim_second']:.1f} ms of "
              "wall; cProfile shares):")
        for layer, ms in p["layers_ms_per_sim_second"].items():
            print(f"  {layer:<32} {ms:7.2f} ms  {p['share'][layer] * 100:5.1f}%")
    if "repr" in doc:
        r = doc["repr"]
        print(f"WalkResult repr ({r['sim_seconds']:.1f} s walk): generated "
              f"{r['generated_chars'] / 1000:.0f} KB in {r['generated_ms']:.1f} ms -> "
              f"{r['short_chars']} chars in {r['short_ms'] * 1000:.0f} us")


if __name__ == "__main__":
    print(json.dumps(child_main(json.loads(sys.argv[1]))))
