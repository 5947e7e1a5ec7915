"""The bounded reads the process tests rely on: a silent child fails the test, never hangs it."""

import subprocess
import sys

import pytest

from tests.cli.procs import end, readline

# A child that says one line, then waits on its stdin (which we never write): silent, alive.
CHILD = "import sys; print('ready', flush=True); sys.stdin.read()"


def child() -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-c", CHILD], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)


def test_a_line_is_read_then_a_silent_child_fails_the_test_with_a_clear_message() -> None:
    proc = child()
    try:
        assert readline(proc.stdout, "the child", 30.0) == "ready\n"
        # nothing more comes: a short deadline (only how long this test waits, not asserted)
        with pytest.raises(pytest.fail.Exception, match=r"the child: no line within 0\.1 s"):
            readline(proc.stdout, "the child", 0.1)
    finally:
        end(proc, 30.0)
    assert proc.returncode == -9  # killed, and reaped
    assert proc.stdout is not None
    assert proc.stdout.closed


def test_an_exited_child_reads_as_end_of_file() -> None:
    proc = subprocess.Popen([sys.executable, "-c", "pass"], stdout=subprocess.PIPE, text=True)
    try:
        assert readline(proc.stdout, "the child", 30.0) == ""
    finally:
        end(proc, 30.0)
    assert proc.returncode == 0
