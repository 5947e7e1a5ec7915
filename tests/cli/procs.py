"""Reading a child process's output without letting a silent child hang the suite.

A blocking ``readline()`` on a pipe waits forever when the child neither writes nor exits (a
hung process, a banner that changed). :func:`readline` reads in a daemon thread and fails the
test after a deadline; the test's ``finally`` then kills the child, which ends the thread's read
with EOF.
"""

from __future__ import annotations

import subprocess
import threading
from typing import IO

import pytest


def readline(stream: IO[str] | None, what: str, timeout: float) -> str:
    """The next line from ``stream`` (a child's pipe), or fail the test naming ``what``."""
    assert stream is not None, f"{what}: the pipe is not captured"
    got: list[str] = []
    failed: list[BaseException] = []

    def read() -> None:
        try:
            got.append(stream.readline())
        except BaseException as exc:  # reported by the test, not lost in the thread
            failed.append(exc)

    thread = threading.Thread(target=read, name=f"readline {what}", daemon=True)
    thread.start()
    thread.join(timeout)
    if thread.is_alive():
        pytest.fail(f"{what}: no line within {timeout:g} s (the process is hung or silent)")
    if failed:
        pytest.fail(f"{what}: reading failed: {failed[0]!r}")
    return got[0]


def end(proc: subprocess.Popen[str], timeout: float) -> None:
    """Kill ``proc`` if it still runs, reap it (bounded) and close its pipes."""
    if proc.poll() is None:
        proc.kill()
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"pid {proc.pid} did not die within {timeout:g} s of SIGKILL")
    for f in (proc.stdin, proc.stdout, proc.stderr):
        if f is not None:
            f.close()
