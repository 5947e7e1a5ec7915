"""hexotica drive on a pseudo-terminal: keys in, the panel read back off the emulated screen."""

from __future__ import annotations

import os
import re
import signal
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.cli.terminal import Terminal

ROOT = Path(__file__).resolve().parents[2]
POSE = r"pose\s+x ([+-]\d+\.\d+) m\s+y ([+-]\d+\.\d+) m\s+heading\s+([+-]\d+\.\d+) deg"
COMMAND = r"command\s+vx ([+-]\d+\.\d+) m/s\s+vy ([+-]\d+\.\d+) m/s\s+wz ([+-]\d+\.\d+) rad/s"

DRIVE = [sys.executable, "-c", "import sys; from hexotica.cli import main; sys.exit(main())",
         "drive"]


def _pose(text: str) -> tuple[float, float, float] | None:
    m = re.search(POSE, text)
    return None if m is None else (float(m[1]), float(m[2]), float(m[3]))


def _command(text: str) -> tuple[float, float, float] | None:
    m = re.search(COMMAND, text)
    return None if m is None else (float(m[1]), float(m[2]), float(m[3]))


@pytest.fixture
def term() -> Iterator[Terminal]:
    t = Terminal(DRIVE, cwd=str(ROOT))
    yield t
    t.close()


def test_keys_change_the_command_and_move_the_robot_and_q_exits_0(term: Terminal) -> None:
    term.wait_text(r"run time")
    start = term.wait_for("the pose", _pose)
    assert term.wait_for("the command", _command) == (0.0, 0.0, 0.0)

    for _ in range(3):  # 3 cm/s: a step in a few seconds
        term.press("up")
    term.wait_for("vx +0.030", lambda t: _command(t) if _command(t) == (0.03, 0.0, 0.0) else None)
    moved = term.wait_for("x growing", lambda t: p if (p := _pose(t)) and p[0] >= start[0] + 0.005
                          else None)
    term.press("a")
    term.wait_for("wz +0.10", lambda t: _command(t) if _command(t) == (0.03, 0.0, 0.1) else None)
    term.wait_for("heading turning", lambda t: p if (p := _pose(t)) and p[2] >= moved[2] + 2.0
                  else None)
    term.press("space")
    term.wait_for("stopped", lambda t: _command(t) if _command(t) == (0.0, 0.0, 0.0) else None)
    term.wait_text(r"space: stop")
    term.press("q")
    assert term.wait_exit() == 0
    term.wait_text(r"stopped \(q\) after \d+\.\d+ s, every leg braked")


def test_ctrl_c_stops_and_exits_130(term: Terminal) -> None:
    term.wait_text(r"run time")
    term.press("up")
    term.wait_text(r"up: drive vx \+0\.010")
    term.press("ctrl-c")
    assert term.wait_exit() == 130
    term.wait_text(r"stopped \(Ctrl-C\)")
    term.wait_text(r"hexotica: interrupted")


def test_sigint_from_elsewhere_stops_and_exits_130() -> None:
    term = Terminal([*DRIVE, "--script", "up,wait 600"], cwd=str(ROOT))
    try:
        term.wait_text(r"up: drive vx \+0\.010")
        os.kill(term.proc.pid, signal.SIGINT)
        assert term.wait_exit() == 130
        term.wait_text(r"hexotica: interrupted")
    finally:
        term.close()
