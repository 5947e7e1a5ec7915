"""--view on the commands, and hexotica replay: options, and a real walk served to a page."""

from __future__ import annotations

import asyncio
import json
import re
import sys
from pathlib import Path
from typing import Any

import aiohttp
import pytest

from hexotica.cli import main


@pytest.mark.parametrize(("argv", "message"), [
    (["walk", "--view", "8765"], "--view needs --realtime"),
    (["walk", "--realtime", "--view", "host:port"], "--view: 'host:port': the port"),
    (["master", "--port", "/dev/null", "--view", "::1:80"], "--view: '::1:80': write an IPv6"),
    (["replay", "x.mcap", "--view", "70000"], "--view: '70000': the port must be 0..65535"),
    (["replay", "x.mcap", "--speed", "0"], "--speed must be within"),
    (["replay", "x.mcap", "--seconds", "nan"], "--seconds must be"),
])
def test_bad_view_options_exit_2_naming_the_option(
        argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


def test_replay_of_a_file_that_is_not_there_fails_in_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(tmp_path / "none.mcap"), "--seconds", "1"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "none.mcap" in err


async def _next(ws: aiohttp.ClientWebSocketResponse, kind: str) -> dict[str, Any]:
    async with asyncio.timeout(10):
        while True:
            msg: dict[str, Any] = json.loads((await ws.receive()).data)
            if msg["type"] == kind:
                return msg


async def test_walk_realtime_serves_the_walk_to_a_page(tmp_path: Path) -> None:
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "hexotica", "walk", "--realtime", "--seconds", "3",
        "--view", "127.0.0.1:0", "--plot", str(tmp_path / "walk.png"),
        stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.PIPE)
    assert proc.stderr is not None
    try:
        async with asyncio.timeout(60):
            while not (m := re.search(rb"live view at (http://\S+)", await proc.stderr.readline())):
                pass
        url = m.group(1).decode()
        origin = url.rstrip("/")
        times: list[float] = []
        async with aiohttp.ClientSession() as http, \
                http.ws_connect(f"{origin}/ws", origin=origin) as ws:
            assert (await _next(ws, "hello"))["mode"] == "live"
            for _ in range(5):
                times.append((await _next(ws, "frame"))["t"])
        assert times == sorted(times)
        assert times[-1] > times[0]
        async with asyncio.timeout(60):
            await proc.wait()
        # the walk itself may fail on a machine too busy for real time; the view served it
        assert proc.returncode in (0, 1)
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()


async def test_replay_serves_a_recorded_walk_with_play_and_seek(tmp_path: Path) -> None:
    run = tmp_path / "run.mcap"
    walk = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "hexotica", "walk", "--seconds", "4", "--record", str(run),
        "--plot", str(tmp_path / "walk.png"), stdout=asyncio.subprocess.DEVNULL)
    async with asyncio.timeout(120):
        assert await walk.wait() == 0
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "hexotica", "replay", str(run), "--view", "127.0.0.1:0",
        "--seconds", "30", stderr=asyncio.subprocess.PIPE)
    assert proc.stderr is not None
    try:
        async with asyncio.timeout(60):
            while not (m := re.search(rb"live view at (http://\S+)", await proc.stderr.readline())):
                pass
        origin = m.group(1).decode().rstrip("/")
        async with aiohttp.ClientSession() as http, \
                http.ws_connect(f"{origin}/ws", origin=origin) as ws:
            hello = await _next(ws, "hello")
            assert hello["mode"] == "replay"
            assert hello["end"] - hello["start"] == pytest.approx(4.0, abs=0.1)
            first = (await _next(ws, "frame"))["t"]
            assert first == pytest.approx(hello["start"], abs=1e-4)
            later = (await _next(ws, "frame"))["t"]
            assert later > first  # playing, at the recorded pace
            await ws.send_json({"type": "seek", "t": 3.0})
            await _next(ws, "history")
            assert (await _next(ws, "frame"))["t"] == pytest.approx(3.0, abs=0.03)
    finally:
        proc.terminate()
        async with asyncio.timeout(30):
            await proc.wait()
