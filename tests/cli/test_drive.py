"""hexotica drive: the script parser, the steering loop on virtual time, the panel, the options."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import io
import math
import os
from collections.abc import AsyncIterator, Callable, Coroutine
from pathlib import Path
from typing import Any

import pytest
from rich.console import Console

from hexotica.cli import drive as drive_cli
from hexotica.cli import main
from hexotica.cli.drive import Outcome, Wait, parse_script
from hexotica.cli.drive_panel import FrameWriter, Screen, keys_help, render
from hexotica.control.posing import BodyPose
from hexotica.errors import HexoticaError
from hexotica.node.robot import Robot, RobotFailed
from hexotica.node.simulated import simulated_robot
from hexotica.node.teleop import KEYS, POSE_STEP, POSE_STEP_YAW, STEP_V, STEP_W
from hexotica.runtime import run_virtual
from tests.cli.fake_robot import LEGS, FakeRobot, fake_robot


def test_script_parses_keys_aliases_and_waits() -> None:
    assert parse_script("up, up,wait 2,a,space,wait 0.5,3,q") == [
        "up", "up", Wait(2.0), "a", " ", Wait(0.5), "3", "q"]


@pytest.mark.parametrize(("text", "says"), [
    ("up,jump", "'jump' is not a key"),
    ("wait", "wait takes seconds"),
    ("wait soon", "wait takes seconds"),
    ("wait -1", "wait takes seconds"),
    ("wait nan", "wait takes seconds"),
    ("up,,q", "'' is not a key"),
])
def test_script_refuses_what_is_not_a_key_or_a_wait(text: str, says: str) -> None:
    with pytest.raises(ValueError, match=says):
        parse_script(text)


def _drive(script: str, *, seconds: float | None = None,
           setup: Callable[[FakeRobot], None] | None = None,
           console: Console | None = None) -> tuple[Outcome, FakeRobot, Screen]:
    console = console or Console(file=open("/dev/null", "w"), force_terminal=False)  # noqa: SIM115

    async def go() -> tuple[Outcome, FakeRobot, Screen]:
        async with fake_robot() as robot:
            if setup is not None:
                setup(robot)
            with Screen(console, "test") as screen:
                outcome = await drive_cli.drive(robot, screen, script=parse_script(script),
                                                seconds=seconds)
        return outcome, robot, screen

    try:
        return run_virtual(go())
    finally:
        console.file.close()


def test_keys_become_robot_calls_in_order() -> None:
    outcome, robot, _ = _drive("up,up,wait 1,a,wait 1,2,space,d,q,up")
    assert outcome is Outcome.QUIT
    assert robot.calls == [
        ("drive", STEP_V, 0.0, 0.0),
        ("drive", 2 * STEP_V, 0.0, 0.0),
        ("drive", 2 * STEP_V, 0.0, STEP_W),
        ("gait", "ripple"),
        ("stop",),
        ("drive", 0.0, 0.0, -STEP_W),  # after a stop the command starts from zero
        ("closed",),
    ]


def test_the_pose_keys_step_the_standing_body_and_say_what_is_refused() -> None:
    _, robot, screen = _drive("i,i,j,u,l,k,h,o,i,i,i,i,i,i,up,i,space,q")
    p, y = POSE_STEP, POSE_STEP_YAW
    poses = [c[1:] for c in robot.calls if c[0] == "pose"]
    assert poses[:8] == [(p, 0.0, 0.0, 0.0), (2 * p, 0.0, 0.0, 0.0), (2 * p, p, 0.0, 0.0),
                         (2 * p, p, 0.0, y), (2 * p, 0.0, 0.0, y), (p, 0.0, 0.0, y),
                         (0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, -y)]
    # x past the reach is refused (the fake's 25 mm), the next key steps from the last pose
    assert poses[8:14] == [(k * p, 0.0, 0.0, -y) for k in (1, 2, 3, 4, 5, 6)]
    assert robot.body_pose == BodyPose(5 * p, 0.0, 0.0, -y)
    notes = "\n".join(screen.notes)
    assert "i: refused: pose_body refused: the robot is walking" in notes
    panel = render(robot.snapshot(), title="t").plain
    assert "body     x +0.025 m  y +0.000 m  z +0.000 m  yaw -1.1 deg  (posed over the nominal " \
        "stance)" in panel


def test_a_key_builds_on_the_robots_command_which_another_operator_may_have_changed() -> None:
    def web_view(robot: FakeRobot) -> None:  # steers at 0.5 s, between the two keys
        loop = asyncio.get_running_loop()
        loop.call_later(0.5, lambda: loop.create_task(robot.drive(0.03, 0.0, 0.1)))

    _, robot, _ = _drive("up,wait 1,up,q", setup=web_view)
    assert robot.calls[-2] == ("drive", pytest.approx(0.03 + STEP_V), 0.0, 0.1)


def test_the_pose_moves_while_driven() -> None:
    _, robot, screen = _drive("up,wait 2,a,wait 1,q")
    assert robot.pose.x > 0.015
    assert robot.pose.heading > 0.05
    assert screen.last is not None
    assert screen.last.pose.x > 0.0


def test_a_played_out_script_ends_the_drive() -> None:
    outcome, robot, _ = _drive("up,wait 0.5")
    assert outcome is Outcome.SCRIPT_DONE
    assert robot.calls[-1] == ("closed",)


def test_seconds_end_the_drive_before_the_script() -> None:
    outcome, robot, _ = _drive("up,wait 100,down", seconds=2.0)
    assert outcome is Outcome.TIME
    assert robot.calls == [("drive", STEP_V, 0.0, 0.0), ("closed",)]


def test_ctrl_c_as_a_key_interrupts() -> None:
    outcome, robot, _ = _drive("up,wait 0.5,ctrl-c,down")
    assert outcome is Outcome.INTERRUPTED
    assert robot.calls == [("drive", STEP_V, 0.0, 0.0), ("closed",)]


def test_a_robot_failure_propagates_as_itself_and_the_robot_closes() -> None:
    def failing(robot: FakeRobot) -> None:
        robot.fail_on = "drive"

    with pytest.raises(HexoticaError, match="FATAL"):
        _drive("wait 0.2,up,wait 1,q", setup=failing)


def test_off_a_terminal_each_key_is_a_line_and_the_panel_comes_at_the_end(tmp_path: Any) -> None:
    out = tmp_path / "out.txt"
    console = Console(file=out.open("w"), force_terminal=False, width=100)
    _drive("up,wait 1,3,q", console=console)
    text = out.read_text()
    lines = text.splitlines()
    assert "up: drive vx +0.010 m/s" in lines[0]
    assert "3: gait wave" in lines[1]
    assert "pose     x +0.0" in text
    assert "gait     wave" in text
    assert text.count("FRONT RIGHT") == 1  # the panel once, not once per redraw


def test_panel_shows_pose_command_gait_legs_bus_and_every_key() -> None:
    async def snap() -> Any:
        robot = FakeRobot()
        await robot.drive(0.02, -0.01, 0.3)
        await asyncio.sleep(1.0)
        return robot.snapshot()

    console = Console(width=100, record=True, file=open("/dev/null", "w"))  # noqa: SIM115
    console.print(render(run_virtual(snap()), title="hexotica drive (x)", notes=["a note"],
                         info=["recording run.mcap"]))
    console.file.close()
    text = console.export_text()
    assert "run time    1.00 s" in text
    assert text.splitlines()[1] == "recording run.mcap"
    assert "x +0.0" in text
    assert "heading  +17.2 deg" in text
    assert "vx +0.020 m/s  vy -0.010 m/s  wz +0.30 rad/s  walking" in text
    assert "gait     tripod  stance speed 60 mm/s" in text
    legs = [line.split() for line in text.splitlines() if line.rstrip().endswith("mm/s  -")]
    assert [leg[:3] for leg in legs] == [[*name.split(), "stance"] for name in LEGS]
    assert "10 requests  10 replies" in text
    assert "a note" in text
    entries = [e.strip() for line in keys_help() for e in line.split("  ")[1:] if e.strip()]
    assert len(entries) == len(KEYS)
    for entry in entries:
        assert "  " + entry.strip() in text
    assert max(map(len, keys_help())) <= 78


def _usage(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exited:
        main(argv)
    assert exited.value.code == 2
    return capsys.readouterr().err


def test_stdin_not_a_terminal_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    err = _usage(["drive"], capsys)
    assert "standard input is not a terminal" in err
    assert "--script" in err


@pytest.mark.parametrize(("argv", "says"), [
    (["--script", "up,fly"], "--script: 'fly' is not a key"),
    (["--script", "q", "--faults", "ber=1e-5", "--port", "socket://x:1"], "--faults is for"),
    (["--script", "q", "--seed", "3", "--port", "socket://x:1"], "--seed is for"),
    (["--script", "q", "--baud", "9600"], "--baud is for a line"),
    (["--script", "q", "--echo"], "--echo is for a line"),
    (["--script", "q", "--keep-slaves"], "--keep-slaves is for a line"),
    (["--script", "q", "--margin", "-1"], "--margin"),
    (["--script", "q", "--seconds", "0"], "--seconds"),
    (["--script", "q", "--seconds", "nan"], "--seconds"),
    (["--script", "q", "--faults", "nonsense=1"], "--faults"),
])
def test_bad_options_are_usage_errors(argv: list[str], says: str,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert says in _usage(["drive", *argv], capsys)


def test_the_command_runs_a_script_in_real_time_and_exits_0(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    robots: list[FakeRobot] = []
    monkeypatch.setattr(drive_cli, "open_robot", lambda args: fake_robot(robots))
    assert main(["drive", "--script", "up,wait 0.2,a,wait 0.2,q"]) == 0
    out = capsys.readouterr().out
    assert "up: drive vx +0.010" in out
    assert "a: drive vx +0.010 m/s  vy +0.000 m/s  wz +0.10" in out
    assert "stopped (q) after" in out
    assert "every leg braked" in out
    assert robots[0].calls[-1] == ("closed",)


def _drive_real(script: str, *, seed: int = 0,
                setup: Callable[[Robot], None] | None = None) -> tuple[Outcome, Screen]:
    """The steering loop on the simulated robot, on virtual time."""
    async def go() -> tuple[Outcome, Screen]:
        async with simulated_robot(seed=seed) as robot:
            if setup is not None:
                setup(robot)
            with Screen(Console(file=io.StringIO(), force_terminal=False), "test") as screen:
                async with asyncio.timeout(120):  # virtual seconds: a wedged drive fails
                    outcome = await drive_cli.drive(robot, screen,
                                                    script=parse_script(script), seconds=None)
        return outcome, screen

    return run_virtual(go())


def test_keys_walk_the_simulated_robot_forward_then_turn_it_in_place() -> None:
    _, screen = _drive_real("up,up,up,wait 4,space,a,a,wait 4,q")
    end = screen.last
    assert end is not None
    assert end.sim is not None
    assert end.steps >= 2
    # forward, by odometry and by the simulated feet: 3 cm/s for the 3 s after the start-up
    # (the stop stops the body where it is: no stroke runs on to its end any more)
    assert end.pose.x > 0.07
    assert end.sim.pose.x > 0.07
    assert abs(end.pose.y) < 0.02
    assert end.pose.heading > math.radians(8)  # then counter-clockwise, in place
    assert end.sim.pose.heading > math.radians(8)
    notes = list(screen.notes)
    assert notes[-1].endswith("a: drive vx +0.000 m/s  vy +0.000 m/s  wz +0.20 rad/s")


def test_a_command_the_robot_refuses_is_noted_and_the_drive_goes_on() -> None:
    outcome, screen = _drive_real("up," + "-," * 11 + "wait 0.5,q")
    assert outcome is Outcome.QUIT
    assert "refused: " in screen.notes[-1]
    assert "1 mm/s" in screen.notes[-1]


def test_a_robot_failure_ends_the_drive_with_that_error() -> None:
    def fail_soon(robot: Robot) -> None:
        asyncio.get_running_loop().call_later(1.0, robot.fail, "a slave's node died")

    with pytest.raises(RobotFailed, match="a slave's node died"):
        _drive_real("up,wait 30,q", setup=fail_soon)


def test_the_command_exits_1_with_one_line_when_the_robot_fails(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    real_open = drive_cli.open_robot

    @contextlib.asynccontextmanager
    async def failing(args: argparse.Namespace) -> AsyncIterator[Any]:
        async with real_open(args) as robot:
            asyncio.get_running_loop().call_later(0.5, robot.fail, "leg fault (test)")
            yield robot

    monkeypatch.setattr(drive_cli, "open_robot", failing)
    assert main(["drive", "--script", "up,wait 60"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["hexotica: robot failed: leg fault (test)"]


def test_a_terminal_that_stops_reading_costs_frames_never_the_loop() -> None:
    r, w = os.pipe()
    os.set_blocking(w, False)
    lines = ["x" * 1000] * 20  # 20 kB a frame: the pipe (64 kB) is full after a few
    tail = "last\x1b[K\x1b[J\r\n" + FrameWriter.SHOW
    data = bytearray()

    async def go() -> FrameWriter:
        frames = FrameWriter(w)
        for _ in range(500):  # returns at once though nothing reads
            frames.submit(lines)
        assert 1 <= frames.written < 10
        loop = asyncio.get_running_loop()
        drained = asyncio.Event()

        def readable() -> None:  # now the terminal reads again
            data.extend(os.read(r, 1 << 16))
            if data.endswith(tail.encode()):
                drained.set()

        loop.add_reader(r, readable)
        await asyncio.sleep(0.2)
        frames.submit(lines[:5])  # the newest frame, after a backlog
        await asyncio.sleep(0.2)
        frames.close(["last"])
        await asyncio.wait_for(drained.wait(), 30)
        loop.remove_reader(r)
        return frames

    try:
        frames = asyncio.run(go())
    finally:
        os.close(r)
        os.close(w)
    text = data.decode()
    assert text.startswith(FrameWriter.HIDE)
    assert text.endswith(tail)
    assert text.count(FrameWriter.HIDE) == 1
    # whole frames only: 20 lines of 1000 x each, then the short one, then "last"
    body = text[:-len(tail)]
    assert body.count("x" * 1000) == 20 * (frames.written - 1) + 5
    assert body.endswith(("x" * 1000 + "\x1b[K\r\n") * 4 + "x" * 1000 + "\x1b[K\x1b[J"
                         "\r\x1b[4A")
    assert frames.written < 500


@pytest.mark.parametrize(("flag", "quits"), [([], True), (["--keep-slaves"], False)])
def test_on_a_line_the_slaves_are_told_to_quit_unless_kept(
        flag: list[str], quits: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, Any] = {}

    def connect(port: str, robot: Any, **kw: Any) -> None:
        seen.update(kw, port=port)

    monkeypatch.setattr(Robot, "connect", connect)
    parser = argparse.ArgumentParser()
    drive_cli.configure(parser)
    drive_cli.open_robot(parser.parse_args(["--port", "socket://h:1", "--retries", "5", *flag]))
    assert seen["port"] == "socket://h:1"
    assert seen["retries"] == 5
    assert seen["quit_on_close"] is quits


def test_record_writes_the_drive_as_mcap(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    from hexotica.record import read_recording

    path = tmp_path / "drive.mcap"
    assert main(["drive", "--script", "up,up,up,wait 1.5,a,wait 0.5,q", "--record",
                 str(path)]) == 0
    out = capsys.readouterr().out
    assert f"recording {path}" in out
    rec = read_recording(path)
    assert len(rec.snapshots) > 20  # 50 a second
    commands = {(s.command.vx, s.command.wz) for s in rec.snapshots}
    assert {(0.03, 0.0), (0.03, 0.1)} <= commands  # the keys, as the robot took them
    assert len(rec.transactions) > 10


def test_record_to_a_directory_is_a_usage_error(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert "--record" in _usage(["drive", "--script", "q", "--record", str(tmp_path)], capsys)


def _later(at: float, call: Callable[[], Coroutine[Any, Any, None]]) -> Callable[[Robot], None]:
    """A setup that makes ``call`` from another task (the live page, say) at ``at`` seconds."""
    def setup(robot: Robot) -> None:
        loop = asyncio.get_running_loop()
        made: list[asyncio.Task[None]] = []
        loop.call_later(at, lambda: made.append(loop.create_task(call())))
    return setup


def test_keys_back_to_back_walk_stop_and_quit_at_once() -> None:
    async def go() -> tuple[Outcome, float]:
        async with simulated_robot() as robot:
            with Screen(Console(file=io.StringIO(), force_terminal=False), "test") as screen:
                async with asyncio.timeout(30):
                    outcome = await drive_cli.drive(robot, screen,
                                                    script=parse_script("up,space,q"),
                                                    seconds=None)
                return outcome, robot.now

    outcome, took = run_virtual(go())
    assert outcome is Outcome.QUIT
    assert took < 5.0


def test_a_gait_key_right_after_the_first_walks_in_that_gait() -> None:
    _, screen = _drive_real("up,2,wait 6,q")
    end = screen.last
    assert end is not None
    assert end.gait == "ripple"
    assert end.steps >= 2
    assert end.pose.x > 0.01


def test_a_stop_from_the_page_while_the_terminals_stop_drains_lets_both_return() -> None:
    def setup(robot: Robot) -> None:
        _later(2.05, robot.stop)(robot)

    outcome, screen = _drive_real("up,wait 2,space,q", setup=setup)
    assert outcome is Outcome.QUIT
    assert screen.last is not None
    assert not screen.last.walking


def test_a_drive_from_the_page_overriding_the_terminals_stop_is_noted_and_q_is_read() -> None:
    def setup(robot: Robot) -> None:
        _later(2.05, lambda: robot.drive(0.0, 0.03, 0.0))(robot)

    outcome, screen = _drive_real("up,wait 2,space,wait 1,q", setup=setup)
    assert outcome is Outcome.QUIT
    assert any("stop overridden" in note for note in screen.notes)
