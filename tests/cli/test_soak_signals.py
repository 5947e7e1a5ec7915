"""``hexotica soak`` ends its worker processes on every signal, and a bad ``--dask`` address is
one line.

Real processes; generous timeouts, no durations asserted. Linux only (the children are read
from /proc).
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hexotica import cli
from tests.cli.procs import end, readline

TIMEOUT = 60.0

pytestmark = pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc")


def _children(pid: int) -> set[int]:
    kids: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids |= {int(k) for k in (task / "children").read_text().split()}
        except OSError:
            continue
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _soak(*extra: str) -> subprocess.Popen[str]:
    # long walks, so the workers are still busy when the signal comes
    return subprocess.Popen(
        [sys.executable, "-m", "hexotica", "soak", "--seeds", "4", "--seconds", "600",
         "--faults", "ber=1e-3", "--workers", "2", *extra],
        text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
        start_new_session=True)


def _workers(proc: subprocess.Popen[str]) -> set[int]:
    assert "hexotica soak:" in readline(proc.stderr, "soak's first line", TIMEOUT)
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        kids = {k for k in _children(proc.pid) if _alive(k)}
        if len(kids) >= 2:
            time.sleep(0.5)  # (the workers past their start-up, walking)
            return {k for k in _children(proc.pid) if _alive(k)} | kids
        time.sleep(0.05)
    pytest.fail("the soak's two workers did not start")


def _gone(pids: set[int]) -> set[int]:
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    return {p for p in pids if _alive(p)}


def test_sigterm_ends_the_soak_and_every_worker() -> None:
    proc = _soak()
    try:
        workers = _workers(proc)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=TIMEOUT)
        assert proc.returncode == 143, err
        assert "Traceback" not in err
        assert not _gone(workers), "a worker outlived the soak"
    finally:
        end(proc, TIMEOUT)
        with_group_killed(proc)


def test_two_ctrl_c_50_ms_apart_end_the_soak_and_every_worker() -> None:
    proc = _soak()
    try:
        workers = _workers(proc)
        os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C: the whole process group
        time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=TIMEOUT)
        # 130; or, when the second one comes as the interpreter is already shutting down, the
        # signal's own ending (which a shell also shows as 130)
        assert proc.returncode in (130, -signal.SIGINT), err
        assert "Traceback" not in err
        assert not _gone(workers), "a worker outlived the soak"
    finally:
        end(proc, TIMEOUT)
        with_group_killed(proc)


def test_a_worker_dies_with_its_parent_even_on_sigkill() -> None:
    proc = _soak()
    try:
        workers = _workers(proc)
        proc.kill()
        proc.wait(TIMEOUT)
        assert not _gone(workers), "a worker outlived its killed parent"
    finally:
        end(proc, TIMEOUT)
        with_group_killed(proc)


def with_group_killed(proc: subprocess.Popen[str]) -> None:
    """Leave nothing behind, whatever the test found."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)


needs_dask = pytest.mark.skipif(importlib.util.find_spec("distributed") is None,
                                reason="needs the dask extra")


@needs_dask
@pytest.mark.parametrize(("address", "says"), [
    ("", "--dask: give the scheduler's address"),
    ("bogus://x", "unknown address scheme 'bogus'"),
    ("tcp://", "no host in the address"),
])
def test_a_dask_address_no_scheduler_can_have_is_a_usage_error(
        address: str, says: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["soak", "--seeds", "1", "--seconds", "1", "--dask", address])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert says in err
    assert len(err.strip().splitlines()) == 1


@needs_dask
def test_a_dask_scheduler_that_does_not_answer_is_one_line_after_a_few_seconds(
        capsys: pytest.CaptureFixture[str]) -> None:
    import socket

    with socket.socket() as s:  # a port with nothing listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert cli.main(["soak", "--seeds", "1", "--seconds", "1", "--dask",
                     f"tcp://127.0.0.1:{port}"]) == 1
    err = capsys.readouterr().err
    assert f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port} (tried for 5 s)" in err
    assert "Traceback" not in err
