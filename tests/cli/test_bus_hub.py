import asyncio
import os
import re
import signal
import sys

import pytest

from hexotica import cli
from hexotica.cli import UsageError
from hexotica.cli.bus import parse_listen
from hexotica.devices import open_serial
from hexotica.node.hub import Hub, HubError

TIMEOUT = 10.0


async def read_exactly(reader: asyncio.StreamReader, n: int) -> bytes:
    return await asyncio.wait_for(reader.readexactly(n), TIMEOUT)


class Changes:
    """The hub's drop-count changes, awaitable."""

    def __init__(self) -> None:
        self.seen: list[tuple[int, str]] = []
        self.event = asyncio.Event()

    def __call__(self, count: int, what: str) -> None:
        self.seen.append((count, what))
        self.event.set()

    async def until(self, count: int) -> None:
        async def wait() -> None:
            while not self.seen or self.seen[-1][0] != count:
                self.event.clear()
                await self.event.wait()

        await asyncio.wait_for(wait(), TIMEOUT)


@pytest.mark.parametrize("baud", [None, 1_000_000])
async def test_hub_relays_between_three_tcp_clients_and_counts_drops(baud: int | None) -> None:
    changes = Changes()
    hub = Hub(baud=baud, on_change=changes)
    host, port = await hub.start("127.0.0.1", 0)
    clients = [await asyncio.open_connection(host, port) for _ in range(3)]
    await changes.until(3)
    (ra, wa), (rb, wb), (rc, wc) = clients
    wa.write(b"\x00request\x00")
    assert await read_exactly(rb, 9) == b"\x00request\x00"
    assert await read_exactly(rc, 9) == b"\x00request\x00"
    wb.write(b"\x00reply\x00")
    # Nobody hears their own bytes without --echo: an echo of a's request would have reached a
    # before b's reply (the hub relayed the request before b could answer it), and the same for
    # b's reply before c's next frame.
    assert await read_exactly(ra, 7) == b"\x00reply\x00"
    assert await read_exactly(rc, 7) == b"\x00reply\x00"
    wc.write(b"\x00next\x00")
    assert await read_exactly(rb, 6) == b"\x00next\x00"
    assert await read_exactly(ra, 6) == b"\x00next\x00"
    wc.close()
    await wc.wait_closed()
    await changes.until(2)
    await hub.close()
    for writer in (wa, wb):
        writer.close()
        await writer.wait_closed()
    assert [n for n, _ in changes.seen] == [1, 2, 3, 2, 1, 0]
    assert all(what.startswith("+127.0.0.1:") for _, what in changes.seen[:3])


@pytest.mark.parametrize("baud", [None, 1_000_000])
async def test_drops_that_leave_together_are_counted_down_one_by_one(baud: int | None) -> None:
    changes = Changes()
    hub = Hub(baud=baud, on_change=changes)
    host, port = await hub.start("127.0.0.1", 0)
    clients = [await asyncio.open_connection(host, port) for _ in range(3)]
    await changes.until(3)
    for _, writer in clients:  # all three at once, nothing awaited in between
        writer.close()
    await changes.until(0)
    for _, writer in clients:
        await writer.wait_closed()
    await hub.close()
    assert [n for n, _ in changes.seen] == [1, 2, 3, 2, 1, 0]
    assert all(what.startswith("-127.0.0.1:") for _, what in changes.seen[3:])


async def test_hub_with_echo_returns_a_drops_own_bytes() -> None:
    hub = Hub(echo=True)
    host, port = await hub.start("127.0.0.1", 0)
    reader, writer = await asyncio.open_connection(host, port)
    writer.write(b"me")
    assert await read_exactly(reader, 2) == b"me"
    writer.close()
    await writer.wait_closed()
    await hub.close()


async def test_hub_that_cannot_listen_says_why() -> None:
    first = Hub()
    _, port = await first.start("127.0.0.1", 0)
    with pytest.raises(HubError, match=rf"^cannot listen on 127\.0\.0\.1:{port}: "):
        await Hub().start("127.0.0.1", port)
    await first.close()


@pytest.mark.parametrize("text", ["nope", "127.0.0.1", ":80", "127.0.0.1:http", "h:70000"])
def test_bad_listen_values_are_usage_errors(text: str) -> None:
    with pytest.raises(UsageError, match="expected HOST:PORT"):
        parse_listen(text)


def test_listen_accepts_names_and_bracketed_ipv6() -> None:
    assert parse_listen("localhost:0") == ("localhost", 0)
    assert parse_listen("[::1]:4850") == ("::1", 4850)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["bus", "--listen", "nope"], "--listen 'nope': expected HOST:PORT"),
        (["bus", "--baud", "0"], "--baud must be an integer >= 300 and <= 4000000, got 0"),
        (["bus", "--faults", "ber=9"], "--faults: fault ber must be a probability"),
        (["bus", "--faults", "garbage=inf"], "--faults: fault garbage must be finite and >= 0"),
    ],
)
def test_bus_command_exits_2_on_bad_use(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


async def test_bus_command_serves_socket_urls_and_stops_cleanly_on_ctrl_c() -> None:
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "hexotica", "bus", "--listen", "127.0.0.1:0", "--baud", "115200",
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        assert proc.stdout is not None
        first = (await asyncio.wait_for(proc.stdout.readline(), TIMEOUT)).decode()
        match = re.search(r"listening on 127\.0\.0\.1:(\d+) \(115200 baud", first)
        assert match, first
        url = f"socket://127.0.0.1:{match[1]}"
        ends = [open_serial(url, 115200) for _ in range(3)]
        await ends[0].write(b"\x00abc\x00")
        for end in ends[1:]:
            got = b""
            while len(got) < 5:
                got += await asyncio.wait_for(end.read(), TIMEOUT)
            assert got == b"\x00abc\x00"
        for end in ends:
            await end.close()
        proc.send_signal(signal.SIGINT)
        out, err = await asyncio.wait_for(proc.communicate(), TIMEOUT)
        assert proc.returncode == 0, err
        assert "3 drops" in out.decode()
        assert "stopped" in out.decode()
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()


def test_bus_command_exits_1_with_one_line_when_the_address_is_taken(
    capsys: pytest.CaptureFixture[str],
) -> None:
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert cli.main(["bus", "--listen", f"127.0.0.1:{port}"]) == 1
    err = capsys.readouterr().err
    assert err == f"hexotica: cannot listen on 127.0.0.1:{port}: Address already in use\n"
