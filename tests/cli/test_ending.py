"""How the commands that drive legs end: the legs brake before the view and the recording close,
and SIGTERM brakes as Ctrl-C does (exit 143, the recording finished).

The in-process tests replace the view or the recording by a context that looks at the robot as
it is left; the subprocess tests send SIGTERM to a real command and wait with generous
timeouts, asserting no durations.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import signal
import subprocess
import sys
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import pytest

from hexotica import cli
from hexotica.cli import drive as drive_cli
from hexotica.cli import master as master_cli
from hexotica.cli import walk as walk_cli
from hexotica.proto import Quit, StopLeg
from tests.cli.procs import end, readline
from tests.rigs import BusRig, on_bus

TIMEOUT = 60.0


class Seen:
    """What a context around the run saw of the robot when it was left."""

    def __init__(self) -> None:
        self.at_exit: list[dict[str, Any]] = []


def _looking(seen: Seen, look: Any) -> Any:
    @contextlib.asynccontextmanager
    async def around(robot: Any, where: object, **kw: object) -> AsyncIterator[None]:
        yield None
        seen.at_exit.append(look(robot))

    return around


def _braked(robot: Any) -> dict[str, Any]:
    return {"emergency_copies": robot.master.stats.emergency_copies}


def test_drive_brakes_before_the_view_and_the_recording_close(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    seen = Seen()
    monkeypatch.setattr(drive_cli, "viewing", _looking(seen, _braked))
    monkeypatch.setattr(drive_cli, "recording", _looking(seen, _braked))
    argv = ["drive", "--script", "up,up,wait 0.5,q", "--view", "127.0.0.1:0", "--record",
            str(tmp_path / "d.mcap")]
    assert cli.main(argv) == 0
    assert len(seen.at_exit) == 2  # the view, then the recording
    for state in seen.at_exit:
        assert state["emergency_copies"] >= 1  # every leg braked already
    assert "every leg braked" in capsys.readouterr().out


def test_walk_brakes_before_the_recording_closes(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    seen = Seen()
    monkeypatch.setattr(walk_cli, "recording", _looking(seen, _braked))
    argv = ["walk", "--seconds", "3", "--record", str(tmp_path / "w.mcap"), "--plot",
            str(tmp_path / "w.png")]
    assert cli.main(argv) == 0
    capsys.readouterr()
    (state,) = seen.at_exit
    assert state["emergency_copies"] >= 1


def test_master_brakes_and_quits_before_the_view_closes_and_says_so_after(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    seen = Seen()

    async def t(rig: BusRig) -> None:
        import hexotica.devices

        def heard(robot: object) -> dict[str, Any]:
            out = capsys.readouterr().out
            broadcasts = [f.message for _, f in rig.line.heard if f.broadcast]
            return {"broadcasts": broadcasts, "printed": out}

        monkeypatch.setattr(master_cli, "viewing", _looking(seen, heard))
        monkeypatch.setattr(hexotica.devices, "open_serial",
                            lambda port, baud, **kw: rig.bus.attach("cli master"))
        parser = argparse.ArgumentParser()
        master_cli.configure(parser)
        args = parser.parse_args(["--port", "sim://", "--steps", "2", "--view", "127.0.0.1:0",
                                  "--margin", "0.002"])
        master_cli._check(args)
        assert await master_cli._main(args, rig.desc) == 0

    on_bus(t)
    (state,) = seen.at_exit
    assert StopLeg(0xFF) in state["broadcasts"]
    assert state["broadcasts"][-1] == Quit()
    assert "; QUIT sent" in state["printed"]  # printed once sent, before the view closed


# -- SIGTERM, real processes ------------------------------------------------------------------


def hexotica(*args: str, **kw: Any) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "hexotica", *args], text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            stdin=subprocess.DEVNULL, **kw)


def _terminated(proc: subprocess.Popen[str]) -> tuple[str, str]:
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 143, err
    assert "hexotica: terminated" in err
    assert "Traceback" not in err
    return out, err


def _braked_and_finished(path: Path) -> None:
    from hexotica.record import read_recording

    rec = read_recording(path)
    assert rec.summary, "the recording was cut, not finished"
    stops = [t for t in rec.transactions if t.request == StopLeg(0xFF)]
    assert len(stops) >= 2  # the emergency stop's copies, recorded as sent


def test_sigterm_brakes_drive_and_finishes_its_recording(tmp_path: Path) -> None:
    path = tmp_path / "drive.mcap"
    proc = hexotica("drive", "--script", "up,up,wait 60", "--record", str(path))
    try:
        line = readline(proc.stdout, "drive's first key", TIMEOUT)
        while "up: drive" not in line:
            line = readline(proc.stdout, "drive's first key", TIMEOUT)
        _terminated(proc)
        _braked_and_finished(path)
    finally:
        end(proc, TIMEOUT)


def test_sigterm_brakes_walk_and_finishes_its_recording(tmp_path: Path) -> None:
    path = tmp_path / "walk.mcap"
    proc = hexotica("walk", "--realtime", "--seconds", "60", "--record", str(path), "--view",
                    "127.0.0.1:0", "--plot", str(tmp_path / "w.png"))
    try:
        line = readline(proc.stderr, "walk's live view line", TIMEOUT)
        assert "live view at" in line, line
        _terminated(proc)
        _braked_and_finished(path)
    finally:
        end(proc, TIMEOUT)


def test_sigterm_ends_replay(tmp_path: Path) -> None:
    path = tmp_path / "w.mcap"
    made = hexotica("walk", "--seconds", "3", "--record", str(path), "--plot",
                    str(tmp_path / "w.png"))
    made.communicate(timeout=TIMEOUT)
    assert made.returncode == 0
    proc = hexotica("replay", str(path), "--view", "127.0.0.1:0")
    try:
        line = readline(proc.stderr, "replay's first line", TIMEOUT)
        while "live view at" not in line:
            line = readline(proc.stderr, "replay's live view line", TIMEOUT)
        _terminated(proc)
    finally:
        end(proc, TIMEOUT)


def test_sigterm_handler_does_not_outlive_the_block() -> None:
    from hexotica.cli.ending import sigterm_cancels

    async def t() -> None:
        async with sigterm_cancels():
            await asyncio.sleep(0)
        loop = asyncio.get_running_loop()
        assert not loop.remove_signal_handler(signal.SIGTERM)  # none left

    asyncio.run(t())


# -- Ctrl-C while the command is still importing ----------------------------------------------

_INTERRUPT_AT_IMPORT = '''
import importlib.abc, os, signal, sys

class _Interrupt(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == {module!r}:
            sys.meta_path.remove(self)
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C, now, in the middle of the imports
        return None

sys.meta_path.insert(0, _Interrupt())
'''


@pytest.mark.parametrize("module", ["hexotica.cli.walk", "numpy", "hexotica.node.simulation"])
def test_ctrl_c_during_the_imports_is_an_interruption_not_a_traceback(
        tmp_path: Path, module: str) -> None:
    import os

    (tmp_path / "sitecustomize.py").write_text(_INTERRUPT_AT_IMPORT.format(module=module))
    tree = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), tree])}
    proc = subprocess.run([sys.executable, "-m", "hexotica", "walk", "--seconds", "1", "--plot",
                           str(tmp_path / "w.png")], env=env, capture_output=True, text=True,
                          timeout=TIMEOUT, check=False)
    assert proc.returncode == 130, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == "hexotica: interrupted"


def test_sigterm_brakes_drive_on_a_line_of_slave_processes(tmp_path: Path) -> None:
    # the case: hub + three slave processes, drive --port, SIGTERM
    path = tmp_path / "drive.mcap"
    procs: list[subprocess.Popen[str]] = []
    try:
        hub = hexotica("bus", "--listen", "127.0.0.1:0")
        procs.append(hub)
        url = readline(hub.stdout, "hexotica bus's banner", TIMEOUT).rsplit("--port ", 1)[1]
        url = url.strip()
        slaves = [hexotica("slave", "--port", url, "--address", str(a)) for a in (1, 2, 3)]
        procs += slaves
        for s in slaves:
            assert "serving until QUIT" in readline(s.stderr, "a slave's banner", TIMEOUT)
        drive = hexotica("drive", "--port", url, "--margin", "0.05", "--script",
                         "up,up,wait 60", "--record", str(path))
        procs.append(drive)
        line = readline(drive.stdout, "drive's first key", TIMEOUT)
        while "up: drive" not in line:
            line = readline(drive.stdout, "drive's first key", TIMEOUT)
        _terminated(drive)
        _braked_and_finished(path)
        assert all(s.poll() is None for s in slaves)  # braked, left serving (not ours)
    finally:
        for p in procs:
            end(p, TIMEOUT)
