"""``hexotica master``: its main coroutine on virtual time, its command line, and one run with
real processes (a hub, two slaves and the master) on the real clock.

The real-process test waits with generous timeouts and asserts no durations.
"""

import asyncio
import json
import re
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from hexotica import cli
from hexotica.control import description
from hexotica.control.leg_info import LegErrorLatched, LegUnreachable
from hexotica.node.robot import Robot, RobotFailed
from hexotica.proto import ErrorCode, Quit, Severity, StopLeg
from tests.cli.procs import end, readline
from tests.node.test_duplicates import Late
from tests.rigs import BusRig, on_bus

TIMEOUT = 60.0


def _robot(rig: BusRig, **kw: object) -> Robot:
    return Robot(rig.master, rig.desc, **kw)  # type: ignore[arg-type]


def test_the_exercise_takes_every_leg_through_its_via_points_then_quits() -> None:
    async def t(rig: BusRig) -> None:
        async with _robot(rig, quit_on_close=True) as robot:
            await robot.walk("exercise", speed=50, alpha=0.3)
            await robot.wait(steps=5)
            assert robot.steps == 5
            # five via points: 0, 1, 2, 3, then 0 again, where every leg now stands
            for node in rig.nodes.values():
                for leg in node.legs:
                    assert leg.via_ndx == 0
                    assert leg.in_pos
                    assert leg.alpha == pytest.approx(0.3, abs=1e-4)
        assert all(n.quit.is_set() for n in rig.nodes.values())
        broadcasts = [f.message for _, f in rig.line.heard if f.broadcast]
        assert broadcasts[-1] == Quit()
        assert set(broadcasts[:-1]) == {StopLeg(0xFF)}  # braked, then told to quit
        assert rig.master.stats.retries == 0

    on_bus(t)


def test_a_slave_restarted_during_the_exercise_is_recovered_and_the_run_completes() -> None:
    async def t(rig: BusRig) -> None:
        async def crash() -> None:
            await asyncio.sleep(0.5)
            await rig.restart(2)

        async with _robot(rig) as robot:
            crasher = asyncio.create_task(crash())
            await robot.walk("exercise", speed=100)
            await robot.wait(steps=4)
            await crasher
            assert robot.steps == 4
            assert sum(leg.recoveries for leg in robot.remote.of_slave(2)) >= 1
            assert all(leg.in_pos and leg.via_ndx == 3 for leg in rig.nodes[2].legs)

    on_bus(t)


def test_cancelling_the_run_brakes_every_leg_with_a_broadcast_and_leaves_the_slaves() -> None:
    async def run() -> None:
        async with _robot(rig_box[0], quit_on_close=True) as robot:
            await robot.walk("exercise")
            await robot.wait(seconds=60.0)

    rig_box: list[BusRig] = []

    async def t(rig: BusRig) -> None:
        rig_box.append(rig)
        task = asyncio.create_task(run())
        await asyncio.sleep(0.3)
        assert any(leg.moving for n in rig.nodes.values() for leg in n.legs)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        assert not any(leg.moving for n in rig.nodes.values() for leg in n.legs)
        assert not any(n.quit.is_set() for n in rig.nodes.values())
        broadcasts = [f.message for _, f in rig.line.heard if f.broadcast]
        assert len(broadcasts) >= 2  # STOP has no acknowledgement: sent more than once
        assert set(broadcasts) == {StopLeg(0xFF)}

    on_bus(t)


def test_a_fatal_error_ends_the_run_with_the_leg_fault_and_the_legs_braked() -> None:
    async def t(rig: BusRig) -> None:
        async def fatal() -> None:
            await asyncio.sleep(0.3)
            rig.nodes[3].legs[1].errors.notify(ErrorCode.ANG_NO_CHG, 1, 0, Severity.FATAL)

        task = asyncio.create_task(fatal())
        async with _robot(rig) as robot:
            await robot.walk("exercise")
            with pytest.raises(RobotFailed) as exc:
                await robot.wait(steps=20)
        await task
        cause = exc.value.__cause__
        assert isinstance(cause, LegErrorLatched)
        assert (cause.slave, cause.leg, cause.severity) == (3, 1, Severity.FATAL)
        assert robot.failure is cause
        assert not any(leg.moving for n in rig.nodes.values() for leg in n.legs)

    on_bus(t)


def test_a_missing_slave_is_found_by_the_survey_before_anything_moves() -> None:
    async def t(rig: BusRig) -> None:
        with pytest.raises(LegUnreachable, match="slave 3 leg 0"):
            async with _robot(rig):
                raise AssertionError("the robot must not start")
        assert not any(leg.moving for n in rig.nodes.values() for leg in n.legs)

    on_bus(t, addresses=(1, 2), retries=1)


@pytest.mark.parametrize("gait", ["tripod", "ripple", "wave"])
def test_the_walk_gaits_drive_the_slaves(gait: str) -> None:
    async def t(rig: BusRig) -> None:
        async with _robot(rig, quit_on_close=True) as robot:
            await robot.walk(gait, speed=80 if gait == "tripod" else 20)
            await robot.wait(steps=4)
            assert robot.steps >= 4
        assert all(n.quit.is_set() for n in rig.nodes.values())
        assert rig.master.stats.unreachable == 0

    on_bus(t)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--steps", "0"], "--steps must be at least 1, got 0"),
        (["--seconds", "-1"], "--seconds must be a finite number > 0"),
        (["--speed", "300"], "--speed must be 1..255 mm/s, got 300"),
        (["--alpha", "4"], "--alpha must be within -3.1416..3.1416 rad"),
        (["--steps", "2", "--seconds", "3"], "not allowed with argument"),
        (["--gait", "canter"], "invalid choice: 'canter'"),
        (["--retries", "-1"], "--retries must be an integer >= 0 and <= 100, got -1"),
        (["--retries", "1000000"], "--retries must be an integer >= 0 and <= 100, got 1000000"),
        (["--baud", "1"], "--baud must be an integer >= 300 and <= 4000000, got 1"),
        (["--margin", "1e9"], "--margin must be a finite number >= 0 and <= 1, got 1000000000.0"),
        (["--rate", "1e300"], "--rate must be a finite number >= 0.01 and <= 1000, got 1e+300"),
        # NaN fails every comparison and inf never comes: --margin nan|inf used to hang
        (["--margin", "nan"], "--margin must be a finite number >= 0 and <= 1, got nan"),
        (["--margin", "inf"], "--margin must be a finite number >= 0 and <= 1, got inf"),
        (["--margin", "-0.1"], "--margin must be a finite number >= 0 and <= 1, got -0.1"),
        (["--rate", "inf"], "--rate must be a finite number >= 0.01 and <= 1000, got inf"),
        (["--rate", "nan"], "--rate must be a finite number >= 0.01 and <= 1000, got nan"),
        (["--seconds", "inf"], "--seconds must be a finite number > 0, got inf"),
        (["--seconds", "nan"], "--seconds must be a finite number > 0, got nan"),
        (["--alpha", "nan"], "--alpha must be within -3.1416..3.1416 rad, got nan"),
        (["--give-up", "-0.5"], "--give-up: expected a finite number >= 0 and <= 60"),
    ],
)
def test_bad_command_lines_exit_2_saying_what_is_wrong(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["master", "--port", "loop://", *argv])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_the_time_limit_holds_between_two_slow_handler_calls() -> None:
    async def t(rig: BusRig) -> None:
        async with _robot(rig, rate=0.05) as robot:  # one handler call every 20 s
            await robot.walk("tripod", speed=50)
            await robot.wait(seconds=3.0)
            assert robot.steps == 0
            assert robot.now == pytest.approx(3.0, abs=0.5)  # virtual time, not 20 s

    on_bus(t)


def _simulated_line(monkeypatch: pytest.MonkeyPatch, twin: bool = False) -> None:
    """``--port`` opens a SimBus with the three simulated slaves (``twin``: and a second slave
    at address 1 that answers 4 ms after the first); the command runs on virtual time."""
    from hexotica.cli import master
    from hexotica.devices import SimBus
    from hexotica.node.slave import simulated_slave
    from hexotica.runtime import run_virtual

    def open_line(*_: object, **__: object) -> object:
        desc = description.load()
        bus = SimBus(desc.baud)
        loop = asyncio.get_running_loop()
        links: list[object] = [bus.attach(f"slave{addr}") for addr in (1, 2, 3)]
        if twin:
            links.append(Late(bus.attach("twin"), 0.004))
        for link, addr in zip(links, (1, 2, 3, 1), strict=False):
            node, _joints = simulated_slave(link, desc, addr, seed=addr)  # type: ignore[arg-type]
            task = loop.create_task(node.serve())
            task.add_done_callback(lambda t: t.cancelled() or t.exception())
        return bus.attach("master")

    monkeypatch.setattr("hexotica.devices.open_serial", open_line)
    monkeypatch.setattr(master, "run_on_loop", lambda _loop, main: run_virtual(main))


def test_a_run_in_which_no_step_completed_exits_1(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _simulated_line(monkeypatch)
    argv = ["master", "--port", "sim", "--seconds", "3", "--rate", "0.05", "--keep-slaves"]
    assert cli.main(argv) == 1
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1] == "hexotica: no step completed in 3.0 s (--rate 0.05 Hz)"


def test_two_slaves_at_one_address_are_a_warning_and_a_count(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    _simulated_line(monkeypatch, twin=True)
    out_json = tmp_path / "m.json"
    cli.main(["master", "--port", "sim", "--gait", "exercise", "--steps", "1", "--keep-slaves",
              "--json", str(out_json)])
    out, err = capsys.readouterr()
    warnings = [line for line in err.splitlines() if "warning: address" in line]
    assert warnings == ["hexotica master: warning: address 1 answered one request twice: two "
                        "slaves on the line have that address? (both execute every command to it)"]
    twice = json.loads(out_json.read_text())["duplicate_replies"]
    assert set(twice) == {"1"}
    assert twice["1"] >= 1
    assert f"duplicate replies: address 1 answered {twice['1']} requests twice" in out


def test_a_run_that_walks_exits_0_on_the_simulated_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _simulated_line(monkeypatch)
    assert cli.main(["master", "--port", "sim", "--steps", "2", "--keep-slaves"]) == 0
    out, err = capsys.readouterr()
    assert "hexotica master: 2 steps in" in out
    assert "duplicate" not in out + err


def test_no_slave_on_the_line_is_one_line_and_exit_1(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # loop:// hears only our own requests: no slave answers (on the real clock: two attempts
    # of about 3 ms each, nothing asserted about time)
    out = tmp_path / "stats.json"
    argv = ["master", "--port", "loop://", "--retries", "1", "--margin", "0.001", "--give-up",
            "0", "--json", str(out)]
    assert cli.main(argv) == 1
    captured = capsys.readouterr()
    last = captured.err.strip().splitlines()[-1]
    assert last.startswith("hexotica: slave 1 leg 0 did not answer ReqStatus (2 attempts)")
    assert "transactions: 1 requests, 0 replies, 1 retries" in captured.out
    data = json.loads(out.read_text())
    assert data["summary"]["unreachable"] == 1
    assert data["per_slave"]["1"]["timeouts"] == 2


@pytest.mark.pure_only
def test_the_turnaround_is_counted_at_the_baud_given_on_the_command_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # PROTOCOL.md section 3: max(1 ms, 3.5 characters) at the line's rate, which --baud sets
    from hexotica.node import bus_master as master_node

    seen: list[float] = []

    class Recording(master_node.BusMaster):
        def __init__(self, *args: object, **kw: object) -> None:
            super().__init__(*args, **kw)  # type: ignore[arg-type]
            seen.append(self.turnaround)

    monkeypatch.setattr(master_node, "BusMaster", Recording)
    argv = ["master", "--port", "loop://", "--baud", "9600", "--retries", "0", "--margin",
            "0.001", "--loop", "default"]
    assert cli.main(argv) == 1  # nobody on loop:// answers
    capsys.readouterr()
    assert seen == [pytest.approx(3.5 * 10 / 9600)]


# -- real processes -----------------------------------------------------------------------------


def two_slave_robot(tmp_path: Path) -> Path:
    """The packaged description with two slaves of three legs each."""
    text = (Path(description.__file__).parent.parent / "data" / "robot.toml").read_text()
    head = text[: text.index("[[slaves]]")]
    path = tmp_path / "robot.toml"
    path.write_text(
        head
        + '[[slaves]]\naddress = 1\nlegs = [ { module = "FRONT", side = "RIGHT" }, '
        '{ module = "FRONT", side = "LEFT" }, { module = "MID", side = "RIGHT" } ]\n\n'
        '[[slaves]]\naddress = 2\nlegs = [ { module = "MID", side = "LEFT" }, '
        '{ module = "REAR", side = "RIGHT" }, { module = "REAR", side = "LEFT" } ]\n'
    )
    description.load(path)  # valid
    return path


def hexotica(*args: str, **kw: Any) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "hexotica", *args], text=True, **kw)


def test_master_walks_two_slave_processes_over_the_hub_then_quits_them(tmp_path: Path) -> None:
    desc = two_slave_robot(tmp_path)
    procs: list[subprocess.Popen[str]] = []
    hub = hexotica("bus", "--listen", "127.0.0.1:0", stdout=subprocess.PIPE)
    procs.append(hub)
    try:
        banner = readline(hub.stdout, "hexotica bus's banner", TIMEOUT)
        assert "--port " in banner, banner
        url = banner.rsplit("--port ", 1)[1].strip()
        slaves = [
            hexotica("slave", "--port", url, "--address", str(a), "--robot", str(desc),
                     stderr=subprocess.PIPE)
            for a in (1, 2)
        ]
        procs += slaves
        for s in slaves:
            assert "serving until QUIT" in readline(s.stderr, "a slave's banner", TIMEOUT)
        common = ["master", "--port", url, "--robot", str(desc), "--margin", "0.05"]
        # first a run that Ctrl-C ends: the legs are braked, the slaves keep serving
        first = hexotica(*common, "--gait", "exercise", "--seconds", "60", "--keep-slaves",
                         stderr=subprocess.PIPE, stdout=subprocess.PIPE)
        procs.append(first)
        started = readline(first.stderr, "hexotica master's first line", TIMEOUT)
        assert "hexotica master: exercise for 60 s" in started
        walking = readline(first.stderr, "hexotica master's survey line", TIMEOUT)
        assert "2 slaves answer for 6 legs; walking" in walking
        first.send_signal(signal.SIGINT)
        out, err = first.communicate(timeout=TIMEOUT)
        assert first.returncode == 130
        assert "interrupted" in err
        assert "Traceback" not in err
        assert "broadcasts" in out
        assert all(s.poll() is None for s in slaves)
        # SIGTERM (a service manager's stop) brakes the same way, the STOP sent several times
        term = hexotica(*common, "--gait", "exercise", "--seconds", "60", "--keep-slaves",
                        stderr=subprocess.PIPE, stdout=subprocess.PIPE)
        procs.append(term)
        readline(term.stderr, "hexotica master's first line", TIMEOUT)
        assert "walking" in readline(term.stderr, "hexotica master's survey line", TIMEOUT)
        term.send_signal(signal.SIGTERM)
        out, err = term.communicate(timeout=TIMEOUT)
        assert term.returncode == 143, err  # SIGTERM: braked, then 128 + 15
        assert "Traceback" not in err
        copies = re.search(r"(\d+) broadcasts", out)
        assert copies is not None, out
        assert int(copies.group(1)) >= 2
        assert all(s.poll() is None for s in slaves)
        # then a bounded run of the default gait to its end: QUIT, and both slaves exit 0
        json_path = tmp_path / "run.json"
        record = tmp_path / "run.mcap"
        second = hexotica(*common, "--steps", "3", "--alpha", "0.5", "--json", str(json_path),
                          "--record", str(record), stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE)
        procs.append(second)
        out, err = second.communicate(timeout=TIMEOUT)
        assert second.returncode == 0, err
        assert re.search(r"hexotica master: [34] steps in [0-9.]+ s; QUIT sent", out), out
        assert "QUIT sent" in out
        assert [s.wait(TIMEOUT) for s in slaves] == [0, 0]
        stats = json.loads(json_path.read_text())
        assert stats["summary"]["replies"] == stats["summary"]["requests"] > 6
        assert stats["summary"]["unreachable"] == 0
        # --record: the run's transactions and snapshots, real slaves (no simulation topics)
        from hexotica.record import read_recording

        rec = read_recording(record)
        made = rec.summary["bus"]["requests"] - rec.run["bus_at_start"]["requests"]
        assert len([t for t in rec.transactions if t.addr != 0]) == made > 6
        # the legs braked (and QUIT went out) while it still recorded: the brake is in the file
        broadcasts = [t.request for t in rec.transactions if t.addr == 0]
        assert broadcasts[-1] == Quit()
        assert broadcasts.count(StopLeg(0xFF)) >= 2
        assert rec.snapshots
        assert all(s.sim is None for s in rec.snapshots)
        assert rec.summary["steps"] >= 3
        for s in slaves:
            assert s.stderr is not None
            assert "legs stopped" in s.stderr.read()
    finally:
        for p in procs:
            end(p, TIMEOUT)
