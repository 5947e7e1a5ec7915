"""Same seed, same walk: twice, with the old plant, with coroutine slaves, with asyncio's own
loop iteration, and compiled."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hexotica.bench.walk import is_compiled, package_parent, walk_digest
from hexotica.control import description, simulated
from hexotica.devices import sim_joint_reference
from hexotica.node.batch_walk import RobotSim, WalkConfig, WalkResult
from hexotica.node.bus_master import BusMaster
from hexotica.node.slave import SlaveNode
from hexotica.runtime import VirtualEventLoop, run_virtual

SECONDS = 2.0


def walk(seed: int = 0) -> WalkResult:
    return run_virtual(RobotSim(description.load(), WalkConfig(seconds=SECONDS, seed=seed)).run())


@pytest.fixture(scope="module")
def default_digest() -> str:
    result = walk()
    assert result.failure is None
    assert result.gait.steps > 0
    return walk_digest(result)


def test_two_runs_with_the_same_seed_walk_the_same_walk(default_digest: str) -> None:
    assert walk_digest(walk()) == default_digest
    assert walk_digest(walk(seed=1)) != default_digest


@pytest.mark.pure_only
def test_the_old_plant_walks_the_same_walk_bit_for_bit(
    default_digest: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(simulated, "SimJoint", sim_joint_reference.ReferenceJoint)
    monkeypatch.setattr(simulated, "SimBackend", sim_joint_reference.ReferenceBackend)
    assert walk_digest(walk()) == default_digest


def test_slaves_reading_in_a_coroutine_walk_the_same_walk(
    default_digest: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(SlaveNode, "callback_reads", False)
    assert walk_digest(walk()) == default_digest


def test_a_master_reading_in_a_task_walks_the_same_walk(
    default_digest: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(BusMaster, "callback_reads", False)
    assert walk_digest(walk()) == default_digest


def test_asyncio_s_own_loop_iteration_walks_the_same_walk(
    default_digest: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(VirtualEventLoop, "fast_iterations", False)
    assert walk_digest(walk()) == default_digest


def test_a_walk_result_repr_is_short() -> None:
    result = walk()
    text = repr(result)
    assert text.startswith("WalkResult(tripod, 2.00 s")
    assert len(text) < 200


def compiled_dir() -> Path | None:
    env = os.environ.get("HEXOTICA_COMPILED_DIR")
    root = Path(env) if env else package_parent() / "build" / "compiled"
    return root if is_compiled(root) else None


def test_the_compiled_build_walks_the_same_walk_bit_for_bit(default_digest: str) -> None:
    root = compiled_dir()
    if root is None:
        pytest.skip("no compiled build (python benchmarks/build_compiled.py, or "
                    "HEXOTICA_COMPILED_DIR)")
    cfg = {"plant": "fast", "ticks": True, "callbacks": True, "seconds": SECONDS, "seed": 0,
           "profile": False}
    out = subprocess.run([sys.executable, "-P", "-m", "hexotica.bench.walk", json.dumps(cfg)],
                         env={**os.environ, "PYTHONPATH": str(root)}, cwd=root,
                         capture_output=True, text=True, check=True)
    child = json.loads(out.stdout.strip().splitlines()[-1])
    assert child["compiled"] is True
    assert child["digest"] == default_digest
