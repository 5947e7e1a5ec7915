import argparse
import importlib.util
import json
from pathlib import Path

import pytest

from hexotica.cli import drive as drive_cli
from hexotica.cli import main
from hexotica.runtime import run_virtual

HAVE_MUJOCO = importlib.util.find_spec("mujoco") is not None
needs_mujoco = pytest.mark.skipif(not HAVE_MUJOCO,
                                  reason="the physics extra (mujoco) is not installed")


@needs_mujoco
def test_walk_with_physics_prints_and_writes_the_bodys_figures(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    js = tmp_path / "w.json"
    assert main(["walk", "--physics", "mujoco", "--seconds", "2.5", "--plot",
                 str(tmp_path / "w.png"), "--json", str(js)]) == 0
    doc = json.loads(js.read_text())
    assert doc["physics"]["engine"] == "mujoco"
    assert not doc["physics"]["body_touched_floor"]
    assert doc["failure"] is None
    out = capsys.readouterr().out
    assert "mujoco: body height" in out


@pytest.mark.parametrize("command", [["walk"], ["soak"], ["drive", "--script", "q"]])
def test_physics_without_mujoco_is_refused_before_anything_starts(
        command: list[str], monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "mujoco" else real(name, *a))
    with pytest.raises(SystemExit) as info:
        main([*command, "--physics", "mujoco"])
    assert info.value.code == 2
    assert "pip install 'hexotica[physics]'" in capsys.readouterr().err


@pytest.mark.parametrize(("argv", "says"), [
    (["walk", "--physics", "bullet"], "--physics: invalid choice: 'bullet'"),
    (["drive", "--port", "loop://", "--physics", "mujoco"],
     "--physics is for the simulation, not with --port"),
])
def test_bad_physics_options_exit_2(argv: list[str], says: str,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    assert says in capsys.readouterr().err


@needs_mujoco
def test_drive_builds_the_simulated_robot_on_physics() -> None:
    parser = argparse.ArgumentParser()
    drive_cli.configure(parser)
    args = parser.parse_args(["--physics", "mujoco"])

    async def main_() -> bool:
        async with drive_cli.open_robot(args) as robot:
            return robot.sim is not None and robot.sim.physics is not None

    assert run_virtual(main_())


@needs_mujoco
def test_a_soak_job_walks_on_physics() -> None:
    from hexotica.node.soak import Job, run_job

    physical = run_job(Job(faults="", seed=0, seconds=2.5, physics="mujoco"))
    kinematic = run_job(Job(faults="", seed=0, seconds=2.5))
    assert physical.failure is None
    assert physical.plant_distance_m > 0.05
    assert physical.plant_distance_m != kinematic.plant_distance_m
