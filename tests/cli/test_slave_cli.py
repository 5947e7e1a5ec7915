"""``hexotica slave`` as a user runs it: a real process on a pseudo-terminal.

These run on the real clock (a separate process cannot share virtual time); they wait for
replies with generous timeouts and assert no durations.
"""

import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from hexotica import cli
from hexotica.control.leg import Leg
from hexotica.proto import (
    Ack,
    Decoder,
    ErrorCode,
    Frame,
    Instruction,
    Message,
    Quit,
    ReqStatus,
    Severity,
    SndStatus,
    encode,
)
from tests.cli.procs import end, readline

TIMEOUT = 30.0  # generous: the machine is shared and slow; nothing asserts how long it took


class Pty:
    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        self.path = os.ttyname(self.slave)
        self.decoder = Decoder()

    def request(self, addr: int, seq: int, message: Message) -> Frame:
        os.write(self.master, encode(Frame(addr=addr, seq=seq, message=message)))
        while True:
            ready, _, _ = select.select([self.master], [], [], TIMEOUT)
            assert ready, f"no reply to {message} within {TIMEOUT} s"
            for frame in self.decoder.feed(os.read(self.master, 4096)):
                if frame.reply:
                    return frame

    def close(self) -> None:
        os.close(self.master)
        os.close(self.slave)


@pytest.fixture
def pty() -> Iterator[Pty]:
    p = Pty()
    yield p
    p.close()


def spawn(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "hexotica", "slave", *args],
        stderr=subprocess.PIPE,
        text=True,
    )


def stop(proc: subprocess.Popen[str]) -> None:
    end(proc, TIMEOUT)


def wait_banner(proc: subprocess.Popen[str]) -> str:
    line = readline(proc.stderr, "hexotica slave's banner", TIMEOUT)
    assert "serving until QUIT" in line, line
    return line


def test_slave_on_a_pts_path_serves_until_quit_then_exits_0(pty: Pty) -> None:
    proc = spawn("--port", pty.path, "--address", "3")
    try:
        banner = wait_banner(proc)
        assert "2 legs (REAR RIGHT, REAR LEFT)" in banner
        status = pty.request(3, 1, ReqStatus(1))
        assert isinstance(status.message, SndStatus)
        assert (status.addr, status.seq, status.message.leg) == (3, 1, 1)
        quit_reply = pty.request(3, 2, Quit())
        assert quit_reply.message == Ack(Instruction.QUIT)
        assert proc.wait(TIMEOUT) == 0
        assert proc.stderr is not None
        assert "legs stopped" in proc.stderr.read()
    finally:
        stop(proc)


def test_ctrl_c_stops_the_slave_cleanly(pty: Pty) -> None:
    proc = spawn("--port", pty.path, "--address", "1", "--legs", "3")
    try:
        assert "3 legs" in wait_banner(proc)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(TIMEOUT) == 130
        assert proc.stderr is not None
        err = proc.stderr.read()
        assert "Traceback" not in err
        assert "interrupted" in err
    finally:
        stop(proc)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--port", "loop://", "--address", "0"], "--address must be 1..255, got 0"),
        (["--port", "loop://", "--address", "1", "--legs", "7"], "--legs must be 1..6, got 7"),
        (["--port", "loop://", "--address", "9"], "--address 9 is not in"),
        (["--port", "loop://", "--address", "1", "--baud", "5"],
         "--baud must be an integer >= 300 and <= 4000000, got 5"),
        (["--address", "1"], "the following arguments are required: --port"),
    ],
)
def test_bad_command_lines_exit_2_saying_what_is_wrong(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["slave", *argv])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_a_port_that_cannot_be_opened_is_one_line_exit_1(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert cli.main(["slave", "--port", "/dev/nonexistent-hexotica", "--address", "1"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("hexotica: cannot open /dev/nonexistent-hexotica")
    assert err.count("\n") == 1


def test_a_bad_robot_file_is_one_line_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "robot.toml"
    bad.write_text("[leg]\nlength_1 = -1\n")
    assert cli.main(["slave", "--port", "loop://", "--address", "1", "--robot", str(bad)]) == 1
    err = capsys.readouterr().err
    assert str(bad) in err
    assert err.count("\n") == 1


def test_slaves_in_separate_processes_share_the_bus_hub_and_quit_on_broadcast() -> None:
    hub = subprocess.Popen(
        [sys.executable, "-m", "hexotica", "bus", "--listen", "127.0.0.1:0"],
        stdout=subprocess.PIPE,
        text=True,
    )
    slaves: list[subprocess.Popen[str]] = []
    try:
        banner = readline(hub.stdout, "hexotica bus's banner", TIMEOUT)
        assert "--port " in banner, banner
        url = banner.rsplit("--port ", 1)[1].strip()
        assert url.startswith("socket://127.0.0.1:")
        slaves = [spawn("--port", url, "--address", str(a)) for a in (1, 2)]
        for s in slaves:
            wait_banner(s)
        host, port = url.removeprefix("socket://").split(":")
        with socket.create_connection((host, int(port)), timeout=TIMEOUT) as master:
            master.settimeout(TIMEOUT)
            decoder = Decoder()
            for addr in (1, 2):
                master.sendall(encode(Frame(addr=addr, seq=addr, message=ReqStatus(0))))
                frames: list[Frame] = []
                while not frames:
                    frames = [f for f in decoder.feed(master.recv(4096)) if f.reply]
                assert frames[0].addr == addr
                assert isinstance(frames[0].message, SndStatus)
            master.sendall(encode(Frame(addr=0, seq=9, message=Quit(), broadcast=True)))
            assert [s.wait(TIMEOUT) for s in slaves] == [0, 0]
    finally:
        for s in slaves:
            stop(s)
        end(hub, TIMEOUT)


@pytest.mark.pure_only
def test_a_slave_whose_control_loop_dies_reports_it_and_exits_1(
    pty: Pty, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # In this process (a child could not be made to fail), on a thread, on the real clock.
    def boom(self: Leg) -> None:
        raise RuntimeError("a broken controller")

    monkeypatch.setattr(Leg, "trajectory_tick", boom)
    status: list[int] = []
    argv = ["slave", "--port", pty.path, "--address", "2", "--loop", "default"]
    runner = threading.Thread(target=lambda: status.append(cli.main(argv)), daemon=True)
    runner.start()
    err = ""
    try:
        deadline = time.monotonic() + TIMEOUT
        while "serving until QUIT" not in err:  # the port is open (opening flushes its input)
            assert time.monotonic() < deadline, "no banner"
            time.sleep(0.01)
            err += capsys.readouterr().err
        seq = 0
        while True:  # it answers on: the master learns of it (once the first tick has run)
            seq += 1
            reply = pty.request(2, seq, ReqStatus(1))
            assert isinstance(reply.message, SndStatus)
            if reply.message.error.severity != Severity.NONE or time.monotonic() > deadline:
                break
            time.sleep(0.01)
        assert reply.message.error.num == ErrorCode.CTL_LOOP_FAILED
        assert reply.message.error.severity == Severity.FATAL
        assert pty.request(2, seq + 1, Quit()).message == Ack(Instruction.QUIT)
        runner.join(TIMEOUT)
        assert not runner.is_alive()
    finally:
        if runner.is_alive():  # unblock it: a broadcast QUIT needs no reply
            os.write(pty.master, encode(Frame(addr=0, seq=9, message=Quit(), broadcast=True)))
            runner.join(TIMEOUT)
    assert status == [1]
    err += capsys.readouterr().err
    assert "hexotica: slave 2: control loop failed: RuntimeError: a broken controller" in err
    assert "Traceback" not in err


def test_a_slave_whose_line_breaks_exits_1_in_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    class Broken:
        async def read(self) -> bytes:
            raise ConnectionResetError("line gone")

        async def write(self, data: bytes) -> None:
            pass

        async def close(self) -> None:
            pass

    import hexotica.devices

    monkeypatch.setattr(hexotica.devices, "open_serial", lambda *a, **kw: Broken())
    argv = ["slave", "--port", "loop://", "--address", "1", "--loop", "default"]
    assert cli.main(argv) == 1
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1] == (
        "hexotica: slave 1: stopped: ConnectionResetError: line gone"
    )
    assert "Traceback" not in err
