"""The live page in a real browser (headless Chromium): drawn, ticking, driving, and refusing
a page of another origin. Skipped when no chromium is installed (CI installs it)."""

from __future__ import annotations

import asyncio
import re
from collections.abc import AsyncIterator
from typing import Any

import pytest
from aiohttp import web

import hexotica
from hexotica.bench.chromium import Chromium, Tab, find_chromium
from hexotica.view import ViewServer
from tests.view.fake_robot import FakeRobot

pytestmark = pytest.mark.skipif(find_chromium() is None, reason="no chromium installed")

#: pixels of the body's fill and of the legs' strokes (hip to foot), on the top-view canvas
COUNT_PIXELS = """(() => {
  const c = document.getElementById("top");
  const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
  let body = 0, legs = 0;
  for (let i = 0; i < d.length; i += 4) {
    if (d[i] === 0x3d && d[i + 1] === 0x4f && d[i + 2] === 0x66) body++;
    if (d[i] === 0x59 && d[i + 1] === 0x60 && d[i + 2] === 0x6b) legs++;
  }
  return [body, legs];
})()"""
#: the twist table's numbers as the page shows them (commanded, measured, true), its header
TWIST = """(() => {
  const row = (p) => ["vx", "vy", "wz"].map((k) => Number(
    document.getElementById(`${p}-${k}`).textContent));
  return {cmd: row("cmd"), meas: row("meas"), true: row("true"),
          truthShown: !document.getElementById("truth-row").hidden,
          head: [...document.querySelectorAll("#twist th")].map((th) => th.textContent)};
})()"""
#: pixels of the twist plot's command line (orange) and measured line (red)
TWIST_PIXELS = """(() => {
  const c = document.getElementById("twist-plot");
  const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
  let command = 0, measured = 0;
  for (let i = 0; i < d.length; i += 4) {
    if (d[i] === 0xe0 && d[i + 1] === 0x8a && d[i + 2] === 0x00) command++;
    if (d[i] === 0xc0 && d[i + 1] === 0x39 && d[i + 2] === 0x2b) measured++;
  }
  return [command, measured];
})()"""
SIM_TIME = "Number(document.getElementById('sim-time').textContent)"
#: reply allowance of the simulated master: the simulation runs in real time on a machine that
#: may be busy with other work, and a late reply must not fail the walk under the test
MARGIN = 0.5


@pytest.fixture
async def browser() -> AsyncIterator[Chromium]:
    async with Chromium() as chromium:
        yield chromium


async def _sim_time_advances(tab: Tab) -> float:
    await tab.wait_for(f"{SIM_TIME} > 0")
    t0 = await tab.evaluate(SIM_TIME)
    await tab.wait_for(f"{SIM_TIME} > {t0} + 0.2")
    return float(await tab.evaluate(SIM_TIME))


async def _heading(robot: Any, sign: int) -> float:
    """The robot's heading once its sign is ``sign`` (by more than 0.02 rad)."""
    async with asyncio.timeout(20):
        while True:
            if robot.odometry.heading * sign > 0.02:
                return float(robot.odometry.heading)
            await asyncio.sleep(0.05)


async def test_the_page_draws_the_robot_and_its_keys_turn_it(browser: Chromium) -> None:
    async with hexotica.simulated_robot(seed=0, margin=MARGIN) as robot, \
            ViewServer(robot, "127.0.0.1", 0) as view:
        tab = await browser.tab(view.url)
        t = await _sim_time_advances(tab)
        assert t <= robot.now
        body, legs = await tab.wait_for(f"(({COUNT_PIXELS})[0] > 0) && {COUNT_PIXELS}")
        assert body > 1000  # the body's rectangle, filled
        assert legs > 300  # five legs, 4 px wide (the chosen one is drawn in another colour)
        assert await tab.evaluate("document.querySelectorAll('#legs tr').length") == 6
        assert not robot.walking
        for _ in range(3):
            await tab.press("a")  # turn counter-clockwise: starts walking
        assert await _heading(robot, +1) > 0
        assert robot.command.wz == pytest.approx(0.3)
        # the twist table: commanded beside measured (odometry) and true (simulation)
        measured = await tab.wait_for(
            f"({TWIST}).meas[2] > 0.1 && ({TWIST}).true[2] > 0.1 && {TWIST}")
        assert measured["cmd"] == [0.0, 0.0, 0.3]
        assert all(abs(v) < 0.02 for v in (*measured["meas"][:2], *measured["true"][:2]))
        assert measured["truthShown"]
        assert measured["head"] == ["twist", "vx (m/s)", "vy (m/s)", "wz (rad/s)"]
        # and the plot over time: the command's line (orange) and the measured one (red)
        command, measured_line = await tab.evaluate(TWIST_PIXELS)
        assert command > 20  # (where the command is 0, the measured line is drawn over it)
        assert measured_line > 20
        log = await tab.evaluate("window.hexoticaView.twists")
        assert len(log) > 25
        assert log[-1][1] == [0.0, 0.0, 0.3]
        assert log[-1][2][2] > 0.1
        for _ in range(6):
            await tab.press("d")  # clockwise, until the heading crosses zero
        assert await _heading(robot, -1) < 0
        assert robot.command.wz == pytest.approx(-0.3)
        await tab.evaluate("document.getElementById('btn-stop').click()")
        await tab.wait_for("document.getElementById('cmd-wz').textContent === '0.000'")
        assert robot.command.is_zero
        assert robot.failure is None


async def test_a_page_of_another_origin_cannot_open_the_websocket(browser: Chromium) -> None:
    async with FakeRobot() as robot, ViewServer(robot, "127.0.0.1", 0) as view:
        evil = web.Application()
        script = (f"<script>const ws = new WebSocket('ws://127.0.0.1:{view.port}/ws');"
                  "ws.onopen = () => { document.title = 'opened';"
                  " ws.send(JSON.stringify({type: 'key', key: 'a'})); };"
                  "ws.onclose = (e) => { document.title = 'refused ' + e.code; };</script>")

        async def page(_: web.Request) -> web.Response:
            return web.Response(text=script, content_type="text/html")

        evil.router.add_get("/", page)
        runner = web.AppRunner(evil)
        await runner.setup()
        site = web.TCPSite(runner, "127.0.0.1", 0)
        await site.start()
        try:
            port = runner.addresses[0][1]
            tab = await browser.tab(f"http://127.0.0.1:{port}/")
            title = await tab.wait_for("document.title.startsWith('refused') && document.title")
            assert title == "refused 1006"  # the handshake failed (403)
        finally:
            await runner.cleanup()
        assert view.pages == set()
        assert robot.calls == []


async def test_the_page_waits_for_the_robot_then_labels_what_it_draws(browser: Chromium) -> None:
    robot = FakeRobot()  # not entered yet: no frame comes
    conn = "document.getElementById('conn').textContent"
    async with ViewServer(robot, "127.0.0.1", 0) as view:
        tab = await browser.tab(view.url)
        said = await tab.wait_for(f"window.hexoticaView.hello !== null && {conn}")
        assert said == "connected, waiting for the robot"
        async with robot:
            await tab.wait_for("window.hexoticaView.frames > 0 && "
                               "window.hexoticaView.labels.length > 0")
            said = await tab.evaluate(conn)
            labels = await tab.evaluate("window.hexoticaView.labels")
            alphas = await tab.evaluate(
                "[...document.querySelectorAll('#legs tr')].map((r) => r.cells[4].textContent)")
            speeds = await tab.evaluate(
                "[...document.querySelectorAll('#legs tr')].map((r) => r.cells[5].textContent)")
    assert said == "connected"
    # in the side view's plane the stance pair and the raised pair are one point each
    assert sorted(label["text"] for label in labels) == ["0/1", "2/3"]
    a, b = labels
    assert abs(a["x"] - b["x"]) > 20 or abs(a["y"] - b["y"]) > 12  # apart, not overprinted
    assert len(alphas) == 6
    assert all(re.fullmatch(r"[+-]\d+ deg", text) for text in alphas), alphas
    assert all(re.fullmatch(r"\d+ mm/s", text) for text in speeds), speeds


async def _posed(robot: Any, x: float, yaw: float) -> None:
    """Once the robot stands with its body posed at ``x``, ``yaw``."""
    async with asyncio.timeout(20):
        while True:
            p = robot.body_pose
            if robot.mode is hexotica.Mode.STANDING and p is not None and abs(p.x - x) < 1e-9 \
                    and abs(p.yaw - yaw) < 1e-9:
                return
            await asyncio.sleep(0.05)


async def test_the_pose_buttons_pose_the_body_and_the_page_shows_it(browser: Chromium) -> None:
    async with hexotica.simulated_robot(seed=0, margin=MARGIN) as robot, \
            ViewServer(robot, "127.0.0.1", 0) as view:
        tab = await browser.tab(view.url)
        await _sim_time_advances(tab)
        await tab.evaluate("document.getElementById('btn-pose_forward').click()")
        await _posed(robot, 0.005, 0.0)
        await tab.wait_for("document.getElementById('pose').textContent"
                           ".includes('body posed x +0.005 m')")
        await tab.press("u")  # the key does what the button does
        await _posed(robot, 0.005, 0.02)
        await tab.wait_for("document.getElementById('pose').textContent.includes('yaw +1.1 deg')")
        assert robot.failure is None
