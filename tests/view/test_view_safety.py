"""The view cannot hold up the robot: a page that stops reading, a page that floods, a request
without a Host, loopback Hosts by the rule of ``is_loopback``.

Real sockets on the real loop; no durations asserted beyond generous bounds that fail a hang.
"""

from __future__ import annotations

import asyncio
import base64
import json
import os
import socket
from collections.abc import Callable
from typing import Any

import aiohttp
import pytest

from hexotica.view import ViewServer, is_loopback
from hexotica.view import server as view_server
from tests.view.fake_robot import FakeRobot

#: a hang fails the test after this long (leaving the view is bounded by CLOSE_TIMEOUT)
HANG = getattr(view_server, "CLOSE_TIMEOUT", 2.0) + 20.0
#: the bounds the server keeps (the values it documents, should it not say)
BURST = getattr(view_server, "MESSAGE_BURST", 100)
PER_TURN = getattr(view_server, "MESSAGES_PER_TURN", 8)


async def _stuck_page(port: int) -> socket.socket:
    """A websocket page that completes the handshake and then never reads again."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # (before connect: no tuning)
    sock.setblocking(False)
    loop = asyncio.get_running_loop()
    await loop.sock_connect(sock, ("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    await loop.sock_sendall(sock, (
        f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nOrigin: http://127.0.0.1:{port}\r\n"
        f"Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
        "Sec-WebSocket-Version: 13\r\n\r\n").encode())
    head = b""
    async with asyncio.timeout(HANG):
        while b"\r\n\r\n" not in head:
            head += await loop.sock_recv(sock, 1)
    assert head.startswith(b"HTTP/1.1 101"), head
    return sock


async def _until(condition: Callable[[], bool]) -> None:
    async with asyncio.timeout(HANG):
        while not condition():  # noqa: ASYNC110 (a state of the server and the kernel)
            await asyncio.sleep(0.01)


async def test_leaving_the_view_is_bounded_with_a_page_whose_socket_buffer_is_full() -> None:
    async with FakeRobot() as robot:
        server = ViewServer(robot, "127.0.0.1", 0)
        await server.__aenter__()
        sock = await _stuck_page(server.port)
        try:
            await _until(lambda: bool(server.pages))
            (page,) = server.pages
            for _ in range(12):  # 12 MB: more than the kernel's buffers and aiohttp's hold
                page.send("x" * 1_000_000)
            transport = page.transport
            assert transport is not None
            # the page's writer is now stuck in a drain
            await _until(lambda: transport.get_write_buffer_size() > 100_000)
            async with asyncio.timeout(HANG):
                await server.__aexit__(None, None, None)
            assert transport.is_closing()
        finally:
            sock.close()


def _ws_url(server: ViewServer) -> tuple[str, str]:
    origin = f"http://127.0.0.1:{server.port}"
    return f"{origin}/ws", origin


async def test_a_page_that_floods_is_closed_and_handled_a_few_messages_per_loop_turn() -> None:
    loop = asyncio.get_running_loop()
    turn = 0

    def count_turns() -> None:
        nonlocal turn
        turn += 1
        loop.call_soon(count_turns)

    counting = loop.call_soon(count_turns)
    try:
        async with FakeRobot() as robot, ViewServer(robot, "127.0.0.1", 0) as server:
            turns: list[int] = []
            drive = robot.drive

            async def drive_counted(vx: float, vy: float, wz: float) -> None:
                turns.append(turn)
                await drive(vx, vy, wz)

            robot.drive = drive_counted  # type: ignore[method-assign]
            url, origin = _ws_url(server)
            async with aiohttp.ClientSession() as http, http.ws_connect(url, origin=origin) as ws:
                key = json.dumps({"type": "key", "key": "ArrowUp"})
                for _ in range(5000):  # (a send suspends only when the buffer is full)
                    await ws.send_str(key)
                async with asyncio.timeout(HANG):
                    while not ws.closed:
                        await ws.receive()
                assert ws.close_code == aiohttp.WSCloseCode.POLICY_VIOLATION
            handled = len(turns)
            assert 1 <= handled <= BURST + 10
            per_turn = max(turns.count(t) for t in set(turns))
            assert per_turn <= PER_TURN
    finally:
        counting.cancel()


async def test_a_person_at_the_keys_is_not_a_flood() -> None:
    async with FakeRobot() as robot, ViewServer(robot, "127.0.0.1", 0) as server:
        url, origin = _ws_url(server)
        async with aiohttp.ClientSession() as http, http.ws_connect(url, origin=origin) as ws:
            for _ in range(40):  # a key held down: auto-repeat, 40 in a row
                await ws.send_json({"type": "key", "key": "a"})
            acks = 0
            async with asyncio.timeout(HANG):
                while acks < 40:
                    msg = json.loads((await ws.receive()).data)
                    acks += msg["type"] in ("ack", "error")
            assert not ws.closed
        assert sum(1 for name, _ in robot.calls if name == "drive") == 40


async def _raw(port: int, request: bytes) -> bytes:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    try:
        writer.write(request)
        await writer.drain()
        async with asyncio.timeout(HANG):
            return await reader.read(200)
    finally:
        writer.close()


@pytest.mark.parametrize("request_bytes", [b"GET / HTTP/1.0\r\n\r\n", b"GET / HTTP/1.1\r\n\r\n",
                                           b"GET /ws HTTP/1.1\r\n\r\n"])
async def test_a_request_without_host_gets_400_and_no_traceback(
        request_bytes: bytes, capsys: pytest.CaptureFixture[str],
        caplog: pytest.LogCaptureFixture) -> None:
    async with FakeRobot() as robot, ViewServer(robot, "127.0.0.1", 0) as server:
        answer = await _raw(server.port, request_bytes)
        await asyncio.sleep(0.05)  # (the server logs after it answered)
    assert answer.startswith((b"HTTP/1.0 400", b"HTTP/1.1 400")), answer
    out = capsys.readouterr()
    assert "Traceback" not in out.out + out.err
    assert not [r for r in caplog.records if r.levelname in ("ERROR", "WARNING")]
    assert all(r.exc_info is None for r in caplog.records)


@pytest.mark.parametrize("host", ["127.0.0.2", "localhost", "[::1]", "127.1.2.3"])
def test_every_loopback_host_is_loopback(host: str) -> None:
    assert is_loopback(host)


@pytest.mark.parametrize("host", ["::ffff:127.0.0.1", "[::ffff:127.0.0.1]"])
def test_an_ipv4_mapped_loopback_address_is_loopback(host: str) -> None:
    assert is_loopback(host)


@pytest.mark.parametrize("host", ["evil.example", "127.0.0.1.nip.io", "10.0.0.1",
                                  "::ffff:10.0.0.1"])
def test_other_hosts_are_not_loopback(host: str) -> None:
    assert not is_loopback(host)


async def test_a_view_on_127_0_0_2_answers_the_url_it_prints() -> None:
    try:
        probe = socket.socket()
        probe.bind(("127.0.0.2", 0))
        probe.close()
    except OSError:
        pytest.skip("127.0.0.2 is not usable here")
    async with FakeRobot() as robot, ViewServer(robot, "127.0.0.2", 0) as server:
        assert server.token is None  # loopback
        async with aiohttp.ClientSession() as http:
            async with http.get(server.url) as r:
                assert r.status == 200, await r.text()
            origin = f"http://127.0.0.2:{server.port}"
            async with http.ws_connect(f"{origin}/ws", origin=origin) as ws:
                hello: dict[str, Any] = json.loads((await ws.receive()).data)
                assert hello["type"] == "hello"
            # a foreign name still gets 403 (DNS rebinding)
            async with http.get(server.url, headers={"Host": f"evil.example:{server.port}"}) as r:
                assert r.status == 403
