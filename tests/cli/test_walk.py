"""The whole robot walking on virtual time: gait, master, bus and simulated slaves."""

import json
import re
import sys
import tomllib
from importlib import resources
from pathlib import Path

import pytest

from hexotica.cli import main
from hexotica.control import description
from hexotica.devices import BusFaults, JointFault
from hexotica.node.batch_walk import RobotSim, WalkConfig, WalkResult
from hexotica.runtime import run_virtual


def walk(config: WalkConfig, inject: tuple[float, int, int, JointFault] | None = None,
         start: float = 0.0, desc: description.RobotDescription | None = None) -> WalkResult:
    """Walk ``config``; ``inject`` = (at time, leg, joint, fault) breaks a joint on the way."""
    async def go() -> WalkResult:
        sim = RobotSim(desc or description.load(), config)

        def tick(s: RobotSim) -> None:
            if inject is not None and s.gait is not None:
                at, leg, joint, fault = inject
                import asyncio

                if asyncio.get_running_loop().time() >= at:
                    s.joints[leg][joint].inject(fault)

        return await sim.run(tick)

    return run_virtual(go(), start=start)


def healthy(r: WalkResult) -> None:
    assert r.failure is None
    assert r.observation.errors == []
    assert r.latched_at_end == []
    assert r.master.unreachable == 0
    assert r.bus.collided_bytes == 0


def test_a_tripod_walk_completes_cycles_healthy_and_goes_forward() -> None:
    r = walk(WalkConfig(gait="tripod", seconds=6.0))
    healthy(r)
    assert r.gait.cycles >= 2
    assert r.distance > 0.15  # two cycles of two 6 cm strokes at least
    # the master's estimate agrees with what the simulated feet did
    assert r.plant_distance() == pytest.approx(r.distance, rel=0.2)
    assert 0.05 < r.bus.utilisation < 0.6
    assert r.master.retries == 0


def test_a_ripple_walk_completes_a_cycle_healthy_and_goes_forward() -> None:
    r = walk(WalkConfig(gait="ripple", seconds=7.0))
    healthy(r)
    assert r.gait.cycles >= 1
    assert r.distance > 0.06
    assert r.plant_distance() == pytest.approx(r.distance, rel=0.25)


def test_a_walk_with_slow_slaves_waits_their_turnaround() -> None:
    # bus.turnaround = 25 ms is beyond the master's default deadline allowance unless the
    # master is told of it: it used to find every slave unreachable at once
    doc = tomllib.loads(resources.files("hexotica").joinpath("data/robot.toml").read_text())
    doc["bus"]["turnaround"] = 0.025
    r = walk(WalkConfig(gait="tripod", seconds=4.0), desc=description.parse(doc))
    healthy(r)
    assert r.gait.cycles >= 1
    assert r.master.retries == 0
    assert r.distance > 0.06


def test_a_turned_walk_goes_along_alpha() -> None:
    r = walk(WalkConfig(gait="tripod", seconds=4.0, alpha=0.8))
    healthy(r)
    assert r.distance > 0.08
    assert r.plant_distance() == pytest.approx(r.distance, rel=0.25)


def test_the_same_seed_replays_the_same_walk() -> None:
    cfg = WalkConfig(gait="tripod", seconds=3.0, seed=7, faults=BusFaults(ber=2e-4))
    a, b = walk(cfg), walk(cfg)
    assert a.summary() == b.summary()
    assert a.observation.feet == b.observation.feet
    assert a.master.retries > 0  # the faults were there, and replayed too
    c = walk(WalkConfig(gait="tripod", seconds=3.0, seed=8, faults=BusFaults(ber=2e-4)))
    assert c.observation.feet != a.observation.feet


def test_times_count_from_the_start_of_the_walk_whatever_the_clock() -> None:
    a = walk(WalkConfig(gait="tripod", seconds=3.0))
    b = walk(WalkConfig(gait="tripod", seconds=3.0), start=12345.0)  # as a real clock would
    assert b.gait.log.events[0].t == pytest.approx(a.gait.log.events[0].t)
    assert b.observation.t[0] == pytest.approx(0.0, abs=0.03)
    assert b.gait.steps == a.gait.steps
    assert b.distance == pytest.approx(a.distance, rel=0.02)
    assert b.distance > 0.05


def test_bus_faults_cost_retries_not_the_walk() -> None:
    r = walk(WalkConfig(gait="tripod", seconds=5.0, faults=BusFaults(ber=3e-4, garbage=5)))
    assert r.failure is None
    assert r.master.retries > 0
    assert r.gait.cycles >= 1


def test_a_blocked_joint_takes_its_leg_out_naming_it_and_the_others_walk_on() -> None:
    # REAR LEFT's femur jams at 2 s: its slave latches a STOP, the gait resumes it (the STOP
    # comes back), and the phase times out naming the leg; it is taken out, and the five left
    # walk on in the shifting wave (issue 16: before, a lost rear corner stopped the robot)
    r = walk(WalkConfig(gait="tripod", seconds=15.0), inject=(2.0, 5, 1, JointFault.BLOCKED))
    assert r.failure is None, r.failure
    assert [(name, "timed out" in why) for _, name, why in r.legs_lost] == [("REAR LEFT", True)]
    assert r.gait.name == "wave (5 legs, shifting)"
    assert r.sim_seconds == pytest.approx(15.0, abs=0.05)
    assert any(name == "REAR LEFT" and rec.num == 0 for _, name, rec in r.observation.errors)
    assert len(r.gait.faults) >= 1


def test_the_command_writes_the_picture_and_the_json(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    png, js = tmp_path / "out" / "w.png", tmp_path / "w.json"
    status = main(["walk", "--gait", "ripple", "--seconds", "2", "--seed", "3",
                   "--plot", str(png), "--json", str(js)])
    assert status == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    doc = json.loads(js.read_text())
    assert doc["gait"] == "ripple"
    assert doc["seed"] == 3
    assert doc["errors_latched"] == []
    assert doc["failure"] is None
    assert doc["sim_seconds"] == pytest.approx(2.0, abs=0.05)
    out = capsys.readouterr().out
    assert "hexotica walk: ripple" in out
    assert "errors latched" in out


def test_without_matplotlib_the_walk_still_runs_and_says_why_there_is_no_picture(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    png = tmp_path / "w.png"
    assert main(["walk", "--seconds", "2", "--plot", str(png)]) == 0
    assert not png.exists()
    assert "hexotica[plots]" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "complaint"),
    [
        (["--seconds", "0"], "--seconds"),
        (["--seconds", "nan"], "--seconds"),
        (["--speed", "300"], "--speed"),
        (["--alpha", "4"], "--alpha"),
        (["--faults", "bogus=1"], "--faults"),
        (["--faults", "garbage=inf"], "--faults: fault garbage must be finite"),
        (["--faults", "garbage=1e6"], "--faults: fault garbage must be finite and at most 100000"),
        (["--faults", "latency=nan"], "--faults: fault latency must be finite"),
        (["--gait", "crawl"], "--gait"),
        (["--seed", "x"], "--seed"),
        (["--give-up", "-1"], "--give-up"),
        (["--give-up", "nan"], "--give-up"),
    ],
)
def test_bad_options_exit_2(argv: list[str], complaint: str,
                            capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["walk", *argv])
    assert info.value.code == 2
    assert complaint in capsys.readouterr().err


def test_a_slave_unreachable_during_setup_fails_the_walk_with_summary_picture_and_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 1% bit errors and the old give-up policy (--give-up 0: after one request's attempts):
    # the status asked of every leg before the walk finds a slave unreachable
    png, js = tmp_path / "w.png", tmp_path / "w.json"
    argv = ["walk", "--gait", "ripple", "--seconds", "10", "--faults", "ber=1e-2", "--give-up", "0",
            "--plot", str(png), "--json", str(js)]
    assert main(argv) == 1
    out, err = capsys.readouterr()
    assert "FAILED: slave" in out
    assert re.match(r"hexotica: walk failed: slave \d", err.strip().splitlines()[-1])
    assert png.stat().st_size > 0
    doc = json.loads(js.read_text())
    assert re.match(r"slave \d( leg \d)? did not answer", doc["failure"])
    assert doc["steps"] == 0


def test_a_walk_in_which_no_step_completed_is_not_walked_but_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the first tripod phase takes about 1.2 s: in 0.5 s nothing fails, yet nothing was walked
    js = tmp_path / "w.json"
    assert main(["walk", "--seconds", "0.5", "--plot", str(tmp_path / "w.png"),
                 "--json", str(js)]) == 1
    out, err = capsys.readouterr()
    said = "no step completed in 0.50 s (one tripod phase takes about 1.20 s at this speed)"
    assert "FAILED: no step completed in 0.50 s" in out  # the table wraps the rest
    assert "walked" not in out
    assert err.strip().endswith(f"hexotica: walk failed: {said}")
    assert json.loads(js.read_text())["failure"] == said


def test_a_bad_robot_file_is_one_line_and_exit_1(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "r.toml"
    bad.write_text("[body]\nlength = -1\n")
    assert main(["walk", "--robot", str(bad), "--plot", str(tmp_path / "p.png")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("hexotica: ")
    assert err.count("\n") == 1


def test_a_walk_that_ends_with_a_stop_error_latched_is_not_walked_but_exit_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import dataclasses

    from hexotica.cli import walk as walk_cli
    from hexotica.proto import ErrorCode, ErrorRecord, Severity

    real_walk = walk_cli._walk
    stop = ErrorRecord(ErrorCode.POS_OUT_OF_RNG, 1, 2, Severity.STOP, True)
    warning = ErrorRecord(ErrorCode.MTR_SPD_LTD, 0, 1, Severity.WARNING, True)

    results: list[WalkResult] = []

    def ends_stopped(*args: object, **kw: object) -> WalkResult:
        result = real_walk(*args, **kw)  # type: ignore[arg-type]
        assert result.failure is None
        # as the slaves' status reported it after the walk: one leg still stopped
        results.append(dataclasses.replace(
            result, latched_at_end=[("MID LEFT", stop), ("FRONT RIGHT", warning)]
        ))
        return results[-1]

    monkeypatch.setattr(walk_cli, "_walk", ends_stopped)
    js = tmp_path / "w.json"
    assert main(["walk", "--seconds", "3", "--plot", str(tmp_path / "w.png"),
                 "--json", str(js)]) == 1
    out, err = capsys.readouterr()
    assert "FAILED: ended with a STOP error latched on MID LEFT" in out
    assert "walked" not in out.split("result")[-1]
    said = err.strip().splitlines()[-1]
    assert said.startswith("hexotica: walk failed: ended with a STOP error latched on MID LEFT: ")
    assert "ERR_POS_OUT_OF_RNG" in said
    assert "FRONT RIGHT" not in said  # a warning is no failure
    assert json.loads(js.read_text())["failure"] == said.removeprefix("hexotica: walk failed: ")
    # a leg the robot took out of service and walked on without is the leg-loss logic's
    lost = dataclasses.replace(results[0], legs_lost=[(1.0, "MID LEFT", "dead motor")])
    assert walk_cli.verdict(lost) is None


def test_walk_joint_fault_walks_on_five_legs_and_lists_the_leg_lost(tmp_path: Path) -> None:
    js = tmp_path / "w.json"
    assert main(["walk", "--seconds", "16", "--joint-fault", "MID LEFT:tibia:dead_motor@3",
                 "--plot", str(tmp_path / "w.png"), "--json", str(js)]) == 0
    doc = json.loads(js.read_text())
    assert [lost["leg"] for lost in doc["legs_lost"]] == ["MID LEFT"]
    assert doc["min_stability_margin_m"] > 0
    assert doc["joint_faults"] == ["MID LEFT:tibia:dead_motor@3"]
    assert doc["failure"] is None


@pytest.mark.parametrize(("spec", "message"), [
    ("MID LEFT:knee:blocked@1", "joint 'knee' is not one of coxa, femur, tibia"),
    ("MID LEFT:tibia:melted@1", "fault 'melted' is not one of"),
    ("MIDDLE LEFT:tibia:blocked@1", "no leg 'MIDDLE LEFT'"),
    ("MID LEFT:tibia:blocked", "expected LEG:JOINT:FAULT@SECONDS"),
    ("MID LEFT:tibia:blocked@99", "after the walk's 10 s"),
])
def test_walk_joint_fault_bad_specs_exit_2_saying_what_is_wrong(
        spec: str, message: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["walk", "--joint-fault", spec])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_a_walk_whose_odometry_the_feet_do_not_bear_out_fails() -> None:
    # every leg "in position" within 3 cm, half the stroke (built past the loader, which
    # refuses it): the master counts strokes the feet never made; that is no walk
    import dataclasses

    desc = description.load()
    wide = dataclasses.replace(desc, leg=dataclasses.replace(desc.leg, in_position_tolerance=0.03))
    r = walk(WalkConfig(gait="tripod", seconds=8.0), desc=wide)
    assert r.failure is not None
    assert "odometry and the simulated feet disagree" in r.failure
    assert r.distance > 0.2 > r.plant_distance()


def test_after_a_stop_and_another_gait_the_summary_counts_the_whole_walk() -> None:
    # As a page's keys do it: stop, then a gait key, then walk on in the new gait.
    import asyncio
    import contextlib
    from collections.abc import AsyncIterator

    from hexotica.node.robot import Robot

    before: dict[str, int] = {}

    async def switch(robot: Robot) -> None:
        await robot.wait(seconds=2.0)
        await robot.stop()
        gait = robot.gait_object
        before.update(steps=gait.steps, cycles=gait.cycles, calls=gait.calls)
        await robot.change_gait("ripple")
        await robot.walk("ripple")

    @contextlib.asynccontextmanager
    async def around(robot: Robot) -> AsyncIterator[None]:
        task = asyncio.create_task(switch(robot))
        yield
        await task

    async def go() -> WalkResult:
        return await RobotSim(description.load(), WalkConfig(seconds=6.0)).run(around=around)

    r = run_virtual(go())
    assert r.failure is None
    assert r.gait.name == "ripple"
    assert before["steps"] > 0
    assert r.gait.steps > 0
    s = r.summary()
    assert s["gait"] == "ripple"
    assert s["steps"] == r.steps == before["steps"] + r.gait.steps
    assert s["cycles"] == r.cycles == before["cycles"] + r.gait.cycles
    assert s["handler_calls"] == r.handler_calls == before["calls"] + r.gait.calls


def test_the_summary_has_one_unit_per_quantity_as_the_page_and_panel(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("COLUMNS", "250")
    assert main(["walk", "--seconds", "2", "--alpha", "0.5",
                 "--plot", str(tmp_path / "w.png")]) == 0
    out = capsys.readouterr().out
    assert "alpha +28.6 deg" in out  # degrees, as the page and the drive panel show alpha
    assert re.search(r"\d\.\d{3} m odometry .* \d\.\d{3} m from the simulated feet", out)
    assert re.search(r"odometry x [+-]\d\.\d{3} m, y [+-]\d\.\d{3} m, heading [+-]\d+\.\d deg", out)
    assert re.search(r"min static margin \d\.\d{3} m", out)
    assert " cm" not in out
