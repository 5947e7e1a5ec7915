"""hexotica drive --port: slaves in their own processes behind the hub, on the real clock.

Generous timeouts, no durations asserted."""

from __future__ import annotations

import re
import subprocess
import sys
from typing import Any

from tests.cli.procs import end, readline

TIMEOUT = 60.0


def hexotica(*args: str, **kw: Any) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "hexotica", *args], text=True, **kw)


def test_drive_steers_slave_processes_then_quits_them() -> None:
    procs: list[subprocess.Popen[str]] = []
    hub = hexotica("bus", "--listen", "127.0.0.1:0", stdout=subprocess.PIPE)
    procs.append(hub)
    try:
        url = readline(hub.stdout, "hexotica bus's banner", TIMEOUT).rsplit("--port ", 1)[1]
        url = url.strip()
        slaves = [hexotica("slave", "--port", url, "--address", str(a), stderr=subprocess.PIPE)
                  for a in (1, 2, 3)]
        procs += slaves
        for s in slaves:
            assert "serving until QUIT" in readline(s.stderr, "a slave's banner", TIMEOUT)
        drive = hexotica("drive", "--port", url, "--margin", "0.05", "--script",
                         "up,up,up,wait 1.5,space,q", stdin=subprocess.DEVNULL,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        procs.append(drive)
        out, err = drive.communicate(timeout=TIMEOUT)
        assert drive.returncode == 0, err
        assert "on socket://" in out
        assert "up: drive vx +0.030 m/s" in out
        assert "space: stop" in out
        pose = re.search(r"stopped \(q\) after [0-9.]+ s, every leg braked; odometry "
                         r"x ([+-][0-9.]+) m", out)
        assert pose is not None, out
        assert float(pose[1]) > 0.0
        assert [s.wait(TIMEOUT) for s in slaves] == [0, 0, 0]  # told to QUIT
    finally:
        for p in procs:
            end(p, TIMEOUT)
