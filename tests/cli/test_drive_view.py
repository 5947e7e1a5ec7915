"""hexotica drive --view: the live view served beside the panel, its keys steering the same robot.

A real process on the real clock; generous timeouts, no durations asserted."""

from __future__ import annotations

import asyncio
import re
import signal
import sys

import aiohttp
import pytest

from hexotica.cli import main


async def test_a_page_steers_the_robot_that_drive_runs() -> None:
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "hexotica", "drive", "--view", "127.0.0.1:0",
        "--script", "wait 60,q", stdin=asyncio.subprocess.DEVNULL,
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
    assert proc.stderr is not None
    assert proc.stdout is not None
    try:
        async with asyncio.timeout(60):
            while not (m := re.search(rb"live view at (http://\S+)", await proc.stderr.readline())):
                pass
        origin = m.group(1).decode().rstrip("/")
        async with aiohttp.ClientSession() as http, \
                http.ws_connect(f"{origin}/ws", origin=origin) as ws:
            await ws.send_json({"type": "key", "key": "ArrowUp"})
            async with asyncio.timeout(60):  # the frames show the command taken
                while True:
                    msg = await ws.receive_json()
                    if msg.get("type") == "frame" and msg.get("command", {}).get("vx") == 0.01:
                        break
        proc.send_signal(signal.SIGINT)
        async with asyncio.timeout(60):
            out = (await proc.stdout.read()).decode()
            assert await proc.wait() == 130
        # the panel at the end: the robot hexotica drive ran took the page's key
        assert re.search(r"command\s+vx \+0\.010 m/s", out), out
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()


def test_a_bad_view_address_is_a_usage_error() -> None:
    with pytest.raises(SystemExit) as exited:
        main(["drive", "--script", "q", "--view", "host:port"])
    assert exited.value.code == 2
