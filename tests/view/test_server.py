import asyncio
import json
from collections.abc import AsyncIterator
from typing import Any

import aiohttp
import pytest

from hexotica.node.telemetry import Snapshot
from hexotica.view import Replay, ViewError, ViewServer, parse_address
from tests.view.fake_robot import FakeRobot
from tests.view.test_replay import _snapshots


async def _messages(ws: aiohttp.ClientWebSocketResponse, until: str) -> list[dict[str, Any]]:
    seen = []
    async with asyncio.timeout(10):
        while True:
            msg = json.loads((await ws.receive()).data)
            seen.append(msg)
            if msg["type"] == until:
                return seen


@pytest.fixture
async def view() -> Any:
    async with FakeRobot() as robot, ViewServer(robot, "127.0.0.1", 0) as server:
        yield robot, server


def _origin(server: ViewServer) -> str:
    return f"http://127.0.0.1:{server.port}"


async def test_page_and_its_own_script_are_served_with_a_strict_policy(view: Any) -> None:
    _, server = view
    async with aiohttp.ClientSession() as http:
        async with http.get(server.url) as r:
            assert r.status == 200
            html = await r.text()
            assert 'id="sim-time"' in html
            assert "/static/view.js" in html
            assert "script-src 'self'" in r.headers["Content-Security-Policy"]
        for name in ("view.js", "view.css"):
            async with http.get(f"{_origin(server)}/static/{name}") as r:
                assert r.status == 200
        async with http.get(f"{_origin(server)}/static/server.py") as r:
            assert r.status == 404
    assert "http" not in html.replace("http-equiv", "")  # nothing from the internet


async def test_a_page_gets_hello_history_then_frames_of_the_robot(view: Any) -> None:
    _, server = view
    async with aiohttp.ClientSession() as http, \
            http.ws_connect(f"{_origin(server)}/ws", origin=_origin(server)) as ws:
        seen = await _messages(ws, "frame")
        assert [m["type"] for m in seen[:2]] == ["hello", "history"]
        hello = seen[0]
        assert hello["mode"] == "live"
        assert len(hello["legs"]) == 6
        assert hello["keys"]["ArrowUp"] == "forward"
        assert hello["keys"]["a"] == "turn_left"
        first = seen[-1]
        later = (await _messages(ws, "frame"))[-1]
        assert later["t"] > first["t"]
        assert len(first["side"]) == 6
        assert len(first["feet"]) == 6
        # standing: every foot on the ground; the middle feet stand in line with the corner
        # ones, so the support polygon is the rectangle of the front and rear feet
        assert first["ground"] == [True] * 6
        on_hull = {hello["legs"][i].split()[0] for i in first["support"]}
        assert on_hull == {"FRONT", "REAR"}
        assert len(first["support"]) == 4


async def test_keys_from_the_page_drive_the_robot_as_hexotica_drive_does(view: Any) -> None:
    robot, server = view
    async with aiohttp.ClientSession() as http, \
            http.ws_connect(f"{_origin(server)}/ws", origin=_origin(server)) as ws:
        await ws.send_json({"type": "key", "key": "a"})
        ack = (await _messages(ws, "ack"))[-1]
        assert ack["command"] == {"kind": "drive", "twist": {"vx": 0.0, "vy": 0.0, "wz": 0.1}}
        assert robot.calls[-1] == ("drive", (0.0, 0.0, 0.1))
        await robot.drive(0.05, 0.0, 0.0)  # someone else steers: the page starts from there
        await ws.send_json({"type": "key", "key": "ArrowUp"})
        await _messages(ws, "ack")
        assert robot.calls[-1] == ("drive", (0.06, 0.0, 0.0))
        await ws.send_json({"type": "action", "action": "ripple"})
        await _messages(ws, "ack")
        assert robot.gait == "ripple"
        await ws.send_json({"type": "key", "key": " "})
        await _messages(ws, "ack")
        assert robot.calls[-1] == ("stop", ())


async def test_a_key_from_the_page_past_the_limits_drives_at_their_edge(view: Any) -> None:
    """As hexotica drive's keys do (tests/cli/test_drive_limits.py): the page is told."""
    robot, server = view
    vx = robot.limits.vx
    async with aiohttp.ClientSession() as http, \
            http.ws_connect(f"{_origin(server)}/ws", origin=_origin(server)) as ws:
        await robot.drive(vx - 0.005, 0.0, 0.0)
        await ws.send_json({"type": "key", "key": "ArrowUp"})  # + 0.01 m/s: past the edge
        ack = (await _messages(ws, "ack"))[-1]
        assert robot.calls[-1] == ("drive", (vx, 0.0, 0.0))
        assert ack["command"]["twist"] == {"vx": vx, "vy": 0.0, "wz": 0.0}
        assert "Robot.limits.vx" in ack["limit"]
        await ws.send_json({"type": "key", "key": "ArrowDown"})  # inside: no limit said
        ack = (await _messages(ws, "ack"))[-1]
        assert "limit" not in ack
        assert robot.calls[-1] == ("drive", (round(vx - 0.01, 6), 0.0, 0.0))


async def test_the_pose_keys_from_the_page_pose_the_body(view: Any) -> None:
    robot, server = view
    async with aiohttp.ClientSession() as http, \
            http.ws_connect(f"{_origin(server)}/ws", origin=_origin(server)) as ws:
        await ws.send_json({"type": "key", "key": "i"})
        ack = (await _messages(ws, "ack"))[-1]
        assert ack["command"] == {"kind": "pose",
                                  "pose": {"x": 0.005, "y": 0.0, "z": 0.0, "yaw": 0.0}}
        assert robot.calls[-1] == ("pose_body", (0.005, 0.0, 0.0, 0.0))
        await ws.send_json({"type": "key", "key": "u"})  # from where the body is posed
        await _messages(ws, "ack")
        assert robot.calls[-1] == ("pose_body", (0.005, 0.0, 0.0, 0.02))
        await ws.send_json({"type": "key", "key": "h"})
        await _messages(ws, "ack")
        assert robot.calls[-1] == ("pose_body", (0.0, 0.0, 0.0, 0.0))


@pytest.mark.parametrize("msg", [
    {"type": "key", "key": "q"},
    {"type": "key", "key": "3"},  # the fake has no wave gait: the robot's refusal is shown
    {"type": "action", "action": "fly"},
    {"type": "seek", "t": 1.0},
    [1, 2],
])
async def test_what_the_robot_refuses_is_told_to_the_page(view: Any, msg: object) -> None:
    robot, server = view
    async with aiohttp.ClientSession() as http, \
            http.ws_connect(f"{_origin(server)}/ws", origin=_origin(server)) as ws:
        await ws.send_str(json.dumps(msg))
        err = (await _messages(ws, "error"))[-1]
        assert err["message"]
        assert not any(c[0] in ("stop", "drive") for c in robot.calls)


@pytest.mark.parametrize("origin", ["http://evil.example", "http://127.0.0.1:1", None])
async def test_a_websocket_from_another_origin_is_refused(view: Any, origin: str | None) -> None:
    _robot, server = view
    headers = {} if origin is None else {"Origin": origin}
    async with aiohttp.ClientSession() as http:
        with pytest.raises(aiohttp.WSServerHandshakeError) as err:
            await http.ws_connect(f"{_origin(server)}/ws", headers=headers)
        assert err.value.status == 403
    assert server.pages == set()


async def test_a_foreign_host_name_is_refused_against_dns_rebinding(view: Any) -> None:
    _, server = view
    async with aiohttp.ClientSession() as http:
        # a tunnel's port is fine, and the page's websocket from there too
        tunnel = {"Host": "localhost:9000"}
        async with http.get(f"{_origin(server)}/", headers=tunnel) as r:
            assert r.status == 200
        async with http.ws_connect(f"{_origin(server)}/ws", headers={
                **tunnel, "Origin": "http://localhost:9000"}) as ws:
            assert (await _messages(ws, "hello"))[-1]["mode"] == "live"
        headers = {"Host": f"evil.example:{server.port}"}
        async with http.get(f"{_origin(server)}/", headers=headers) as r:
            assert r.status == 403
        with pytest.raises(aiohttp.WSServerHandshakeError) as err:
            await http.ws_connect(f"{_origin(server)}/ws", headers={
                **headers, "Origin": f"http://evil.example:{server.port}"})
        assert err.value.status == 403


async def test_a_non_loopback_address_needs_the_printed_token() -> None:
    async with FakeRobot() as robot, ViewServer(robot, "0.0.0.0", 0) as server:
        assert server.token
        assert f"?token={server.token}" in server.url
        base = _origin(server)
        async with aiohttp.ClientSession() as http:
            async with http.get(f"{base}/") as r:
                assert r.status == 403
            async with http.get(f"{base}/?token=wrong") as r:
                assert r.status == 403
            async with http.get(f"{base}/?token={server.token}") as r:
                assert r.status == 200
            with pytest.raises(aiohttp.WSServerHandshakeError) as err:
                await http.ws_connect(f"{base}/ws", origin=base)
            assert err.value.status == 403
            async with http.ws_connect(f"{base}/ws?token={server.token}", origin=base) as ws:
                assert (await _messages(ws, "hello"))[-1]["mode"] == "live"


async def test_a_taken_port_is_a_view_error() -> None:
    async with FakeRobot() as robot, ViewServer(robot, "127.0.0.1", 0) as first:
        with pytest.raises(ViewError, match=f"127.0.0.1:{first.port}"):
            async with ViewServer(robot, "127.0.0.1", first.port):
                pass


@pytest.mark.parametrize(("text", "expected"), [
    ("8765", ("127.0.0.1", 8765)),
    ("0.0.0.0:80", ("0.0.0.0", 80)),
    ("localhost:0", ("localhost", 0)),
    ("[::1]:9000", ("::1", 9000)),
])
def test_addresses_parse(text: str, expected: tuple[str, int]) -> None:
    assert parse_address(text) == expected


@pytest.mark.parametrize("text", ["", "host:", ":80", "70000", "::1:80", "a:b"])
def test_bad_addresses_say_what_is_wrong(text: str) -> None:
    with pytest.raises(ValueError, match=r"port|host|IPv6"):
        parse_address(text)


async def test_a_replay_is_served_with_play_pause_and_seek_instead_of_keys() -> None:
    replay = Replay(_snapshots(500), playing=False)  # 1 .. 10.98 s
    async with ViewServer(replay, "127.0.0.1", 0) as server, aiohttp.ClientSession() as http, \
            http.ws_connect(f"{_origin(server)}/ws", origin=_origin(server)) as ws:
        hello = (await _messages(ws, "hello"))[-1]
        assert hello["mode"] == "replay"
        assert hello["end"] == pytest.approx(1.0 + 499 * 0.02)
        frame = (await _messages(ws, "frame"))[-1]
        assert frame["t"] == pytest.approx(1.0)
        assert frame["replay"]["playing"] is False
        assert frame["twist"]["measured"] is None  # one snapshot: nothing measured yet
        await ws.send_json({"type": "seek", "t": 7.0})
        history = (await _messages(ws, "history"))[-1]
        assert history["track"][-1][0] <= 7.0
        frame = (await _messages(ws, "frame"))[-1]
        assert frame["t"] == pytest.approx(7.0)
        # measured again from the snapshots before the new position: 1 cm a tick, 0.5 m/s
        assert frame["twist"]["measured"] == {"vx": 0.5, "vy": 0.0, "wz": 0.0}
        assert history["twists"][-1][2] == [0.5, 0.0, 0.0]
        assert history["twists"][0][0] >= 7.0 - history["window"] - 1e-9
        await ws.send_json({"type": "play"})
        assert (await _messages(ws, "status"))[-1]["playing"] is True
        later = (await _messages(ws, "frame"))[-1]
        assert later["t"] > 7.0
        await ws.send_json({"type": "key", "key": "a"})  # no driving a recording
        assert "replay takes" in (await _messages(ws, "error"))[-1]["message"]


class _Broken(FakeRobot):
    async def telemetry(self) -> AsyncIterator[Snapshot]:
        yield self.snapshot()
        raise RuntimeError("the feed broke")


async def _until_pump_ends(server: ViewServer) -> None:
    async with server:
        assert server._pump is not None
        await asyncio.wait([server._pump], timeout=10)


async def test_a_failure_of_the_feed_is_raised_when_the_view_closes() -> None:
    async with _Broken() as robot:
        server = ViewServer(robot, "127.0.0.1", 0)
        with pytest.raises(RuntimeError, match="the feed broke"):
            await _until_pump_ends(server)
        assert server.latest is not None
