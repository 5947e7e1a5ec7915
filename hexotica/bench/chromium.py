"""A headless Chromium driven over the Chrome DevTools protocol: the view's real browser.

For ``hexotica bench view`` and the tests of the live page. It starts Debian's ``chromium``
(never a downloaded build) with a fresh profile, no network services of its own (no sync,
component updates, QUIC or background requests) and ``--remote-debugging-port=0``; reads the
DevTools address from the browser's stderr; and talks to one tab over aiohttp's websocket
client: :meth:`Tab.evaluate` runs JavaScript in the page, :meth:`Tab.press` sends a real key
event, :meth:`Tab.screenshot` writes a PNG. :func:`find_chromium` is None when no browser is
installed (tests skip then).
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import itertools
import json
import re
import shutil
import tempfile
from pathlib import Path
from typing import Any

import aiohttp

FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-extensions", "--disable-default-apps", "--mute-audio", "--hide-scrollbars",
)
_LISTENING = re.compile(rb"DevTools listening on (ws://\S+)")
#: KeyboardEvent.key -> (code, Windows virtual key code) for the keys the view uses
_KEYS = {
    "ArrowUp": ("ArrowUp", 38), "ArrowDown": ("ArrowDown", 40), "ArrowLeft": ("ArrowLeft", 37),
    "ArrowRight": ("ArrowRight", 39), " ": ("Space", 32), "+": ("Equal", 187),
    "-": ("Minus", 189),
}


class BrowserError(Exception):
    """The browser did not start, or a DevTools call failed."""


def find_chromium() -> str | None:
    for name in ("chromium", "chromium-browser"):
        if path := shutil.which(name):
            return path
    return None


class Tab:
    """One page target over its DevTools websocket."""

    def __init__(self, ws: aiohttp.ClientWebSocketResponse, *, timeout: float = 30.0) -> None:
        self.ws = ws
        #: seconds (of the loop's clock) a DevTools call may take
        self.timeout = timeout
        self._ids = itertools.count(1)
        self._waiting: dict[int, asyncio.Future[dict[str, Any]]] = {}
        self._reader = asyncio.create_task(self._read())

    async def _read(self) -> None:
        async for msg in self.ws:
            if msg.type is not aiohttp.WSMsgType.TEXT:
                continue
            data = json.loads(msg.data)
            fut = self._waiting.pop(data.get("id", -1), None)
            if fut is not None and not fut.done():
                fut.set_result(data)
        for fut in self._waiting.values():
            if not fut.done():
                fut.set_exception(BrowserError("the DevTools connection closed"))

    async def call(self, method: str, **params: Any) -> dict[str, Any]:
        ident = next(self._ids)
        fut: asyncio.Future[dict[str, Any]] = asyncio.get_running_loop().create_future()
        self._waiting[ident] = fut
        await self.ws.send_str(json.dumps({"id": ident, "method": method, "params": params}))
        async with asyncio.timeout(self.timeout):
            reply = await fut
        if "error" in reply:
            raise BrowserError(f"{method}: {reply['error']}")
        result: dict[str, Any] = reply.get("result", {})
        return result

    async def goto(self, url: str, *, seconds: float = 20.0) -> None:
        """Load ``url``; returns when the page has loaded (TimeoutError after ``seconds`` of
        the loop's clock)."""
        # the old document carries a mark; the new one, once loaded, does not
        await self.evaluate("window.__hexoticaOld = true")
        await self.call("Page.navigate", url=url)
        await self.wait_for("!window.__hexoticaOld && document.readyState === 'complete'",
                            seconds=seconds)

    async def evaluate(self, expression: str) -> Any:
        """The value of JavaScript ``expression`` in the page (promises awaited)."""
        r = await self.call("Runtime.evaluate", expression=expression, returnByValue=True,
                            awaitPromise=True)
        if "exceptionDetails" in r:
            raise BrowserError(f"{expression!r}: {r['exceptionDetails'].get('text')} "
                               f"{r['exceptionDetails'].get('exception', {}).get('description')}")
        return r.get("result", {}).get("value")

    async def wait_for(self, expression: str, *, seconds: float = 20.0) -> Any:
        """Poll ``expression`` until it is truthy (TimeoutError after ``seconds``); its value."""
        async with asyncio.timeout(seconds):
            while True:
                if value := await self.evaluate(expression):
                    return value
                await asyncio.sleep(0.05)

    async def press(self, key: str) -> None:
        """A real key press (keydown with its character, keyup), as a user's."""
        code, vk = _KEYS.get(key, (f"Key{key.upper()}" if key.isalpha() else key,
                                   ord(key.upper()) if len(key) == 1 else 0))
        text = key if len(key) == 1 else ""
        common = {"key": key, "code": code, "windowsVirtualKeyCode": vk}
        await self.call("Input.dispatchKeyEvent", type="keyDown", text=text, **common)
        await self.call("Input.dispatchKeyEvent", type="keyUp", **common)

    async def screenshot(self, path: Path) -> None:
        r = await self.call("Page.captureScreenshot", format="png", captureBeyondViewport=True)
        await asyncio.to_thread(path.write_bytes, base64.b64decode(r["data"]))

    async def close(self) -> None:
        await self.ws.close()
        await asyncio.wait([self._reader])


class Chromium:
    """``async with Chromium() as browser: tab = await browser.tab(url)``."""

    def __init__(self, executable: str | None = None, *, width: int = 1120,
                 height: int = 1000, timeout: float = 30.0) -> None:
        self.executable = executable or find_chromium()
        #: seconds of the loop's clock the browser may take to start or answer (on virtual
        #: time, where a wait for the browser alone would jump straight to its deadline, run
        #: it beside something that keeps the clock honest, and give it plenty)
        self.timeout = timeout
        self.size = (width, height)
        self.pid: int | None = None
        self._proc: asyncio.subprocess.Process | None = None
        self._profile: tempfile.TemporaryDirectory[str] | None = None
        self._http: aiohttp.ClientSession | None = None
        self._drain: asyncio.Task[None] | None = None
        self._tabs: list[Tab] = []
        self.devtools = ""

    async def __aenter__(self) -> Chromium:
        if self.executable is None:
            raise BrowserError("no chromium on PATH (apt-get install chromium)")
        self._profile = tempfile.TemporaryDirectory(prefix="hexotica-chromium-")
        self._proc = await asyncio.create_subprocess_exec(
            self.executable, *FLAGS, f"--user-data-dir={self._profile.name}",
            f"--window-size={self.size[0]},{self.size[1]}", "--remote-debugging-port=0",
            "about:blank", stdin=asyncio.subprocess.DEVNULL,
            stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.PIPE)
        self.pid = self._proc.pid
        assert self._proc.stderr is not None
        try:
            async with asyncio.timeout(self.timeout):
                while True:
                    line = await self._proc.stderr.readline()
                    if not line:
                        raise BrowserError("chromium exited before DevTools listened")
                    if m := _LISTENING.search(line):
                        self.devtools = m.group(1).decode()
                        break
        except BaseException:
            await self.__aexit__()
            raise
        self._drain = asyncio.create_task(self._drain_stderr())
        self._http = aiohttp.ClientSession()
        return self

    async def _drain_stderr(self) -> None:
        assert self._proc is not None
        assert self._proc.stderr is not None
        while await self._proc.stderr.read(65536):
            pass

    async def tab(self, url: str) -> Tab:
        """The browser's first tab, navigated to ``url``."""
        assert self._http is not None
        port = self.devtools.split("//", 1)[1].split("/", 1)[0]
        async with self._http.get(f"http://{port}/json/list") as r:
            targets = await r.json()
        page = next(t for t in targets if t.get("type") == "page")
        ws = await self._http.ws_connect(page["webSocketDebuggerUrl"], max_msg_size=0)
        tab = Tab(ws, timeout=self.timeout)
        self._tabs.append(tab)
        await tab.goto(url, seconds=self.timeout)
        return tab

    async def __aexit__(self, *exc: object) -> None:
        for tab in self._tabs:
            await tab.close()
        if self._http is not None:
            await self._http.close()
        if self._proc is not None and self._proc.returncode is None:
            self._proc.terminate()
            try:
                async with asyncio.timeout(10):
                    await self._proc.wait()
            except TimeoutError:
                self._proc.kill()
                await self._proc.wait()
        if self._drain is not None:
            self._drain.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._drain
        if self._profile is not None:
            self._profile.cleanup()
