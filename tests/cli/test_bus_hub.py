import asyncio
import contextlib
import os
import re
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator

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


# -- bad drops: floods, slow and stalled readers, churn ------------------------------------------

QUIT_FRAME = b"\x00QUIT\x00"


async def test_a_paced_flood_is_held_back_and_its_sender_leaving_frees_the_line() -> None:
    from hexotica.node.hub import PACED_BACKLOG, PACED_READ_CHUNK

    changes = Changes()
    hub = Hub(baud=1_000_000, on_change=changes)
    host, port = await hub.start("127.0.0.1", 0)
    listen_r, listen_w = await asyncio.open_connection(host, port)
    _master_r, master_w = await asyncio.open_connection(host, port)
    _flood_r, flood_w = await asyncio.open_connection(host, port)
    await changes.until(3)
    flood_w.write(b"\x55" * 4_000_000)  # 40 s of line time at 1 Mbaud
    heard = 0
    while heard < 20_000:
        heard += len(await asyncio.wait_for(listen_r.read(65536), TIMEOUT))
    assert hub.bus is not None
    queued = max(d.tx_end for d in hub.bus._drops.values()) - hub.bus.time()
    assert queued <= (PACED_BACKLOG + PACED_READ_CHUNK) * hub.bus.byte_time
    # The flooder leaves; what its kernel still holds must not keep the line jammed.
    flood_w.transport.abort()
    await changes.until(2)
    master_w.write(QUIT_FRAME)
    got = b""
    while QUIT_FRAME not in got:
        got = got[-len(QUIT_FRAME):] + await asyncio.wait_for(listen_r.read(65536), TIMEOUT)
    for writer in (listen_w, master_w):
        writer.transport.abort()
    await asyncio.wait_for(hub.close(), TIMEOUT)


async def test_the_unpaced_hub_slows_a_babbler_for_a_slow_drop_instead_of_dropping_it() -> None:
    changes = Changes()
    hub = Hub(on_change=changes)
    host, port = await hub.start("127.0.0.1", 0)
    slow_r, slow_w = await asyncio.open_connection(host, port, limit=4096)
    _fast_r, fast_w = await asyncio.open_connection(host, port)
    await changes.until(2)
    total = 16_000_000  # far more than the 1 MiB the hub buffers for a drop
    fast_w.write(b"\x55" * total)
    await asyncio.sleep(0.5)  # the slow drop is busy elsewhere for a while
    got = 0
    while got < total:
        chunk = await asyncio.wait_for(slow_r.read(1 << 20), TIMEOUT)
        assert chunk, f"the slow drop was dropped after {got} bytes"
        got += len(chunk)
    assert got == total
    assert hub.drop_count == 2
    assert hub.stalled == 0
    for writer in (slow_w, fast_w):
        writer.transport.abort()
    await asyncio.wait_for(hub.close(), TIMEOUT)


async def test_a_drop_that_stops_reading_is_dropped_after_the_stall_timeout() -> None:
    changes = Changes()
    hub = Hub(on_change=changes, stall=0.2)
    host, port = await hub.start("127.0.0.1", 0)
    _stuck_r, stuck_w = await asyncio.open_connection(host, port, limit=1024)  # never reads
    other_r, other_w = await asyncio.open_connection(host, port)
    _fast_r, fast_w = await asyncio.open_connection(host, port)
    await changes.until(3)
    total = 16_000_000
    fast_w.write(b"\x55" * total)
    got = 0
    while got < total:  # the others hear everything: the line goes on without the stuck drop
        got += len(await asyncio.wait_for(other_r.read(1 << 20), TIMEOUT))
    await changes.until(2)
    assert hub.stalled == 1
    stuck_name = changes.seen[0][1][1:]
    assert changes.seen[-1] == (2, f"-{stuck_name}")
    for writer in (stuck_w, other_w, fast_w):
        writer.transport.abort()
    await asyncio.wait_for(hub.close(), TIMEOUT)


@contextlib.contextmanager
def hub_process(*args: str) -> Iterator[tuple[subprocess.Popen[str], int, list[str]]]:
    """``hexotica bus`` in a child: it, its port, and a list its stderr lines gather in."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "hexotica", "bus", "--listen", "127.0.0.1:0", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    out, errs = proc.stdout, proc.stderr
    assert out is not None
    assert errs is not None
    err: list[str] = []
    readers = [threading.Thread(target=lambda: [None for _ in out], daemon=True),
               threading.Thread(target=lambda: err.extend(errs), daemon=True)]
    try:
        match = re.search(r"listening on 127\.0\.0\.1:(\d+)", out.readline())
        assert match
        for thread in readers:
            thread.start()
        yield proc, int(match[1]), err
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        for thread in readers:
            if thread.is_alive() or thread.ident is not None:
                thread.join(TIMEOUT)
        out.close()
        errs.close()


def _babble(port: int, stop: threading.Event) -> None:
    import socket

    with socket.create_connection(("127.0.0.1", port)) as sock:
        sock.settimeout(0.2)
        while not stop.is_set():
            # a full buffer times out: the hub holds the babbler back
            with contextlib.suppress(OSError):
                sock.send(b"\x55" * 4096)


@pytest.mark.parametrize("baud", [[], ["--baud", "115200"]], ids=["unpaced", "paced"])
def test_sigterm_stops_the_hub_while_a_drop_has_stopped_reading(baud: list[str]) -> None:
    import socket
    import time

    stop = threading.Event()
    with hub_process(*baud) as (proc, port, err), socket.socket() as stuck:
        stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stuck.connect(("127.0.0.1", port))  # connected, never reads
        babbler = threading.Thread(target=_babble, args=(port, stop), daemon=True)
        babbler.start()
        try:
            time.sleep(2.0)  # the hub's buffer towards the stuck drop fills
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(TIMEOUT) == 0, "".join(err)
        finally:
            stop.set()
            babbler.join(TIMEOUT)
    assert not any("Traceback" in line for line in err), "".join(err)


def test_connect_and_close_churn_beside_a_babbler_logs_nothing() -> None:
    import socket
    import time

    stop = threading.Event()
    with hub_process() as (proc, port, err):
        babbler = threading.Thread(target=_babble, args=(port, stop), daemon=True)
        babbler.start()
        try:
            t0 = time.monotonic()
            connections = 0
            while time.monotonic() - t0 < 3.0:
                socket.create_connection(("127.0.0.1", port)).close()
                connections += 1
        finally:
            stop.set()
            babbler.join(TIMEOUT)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(TIMEOUT) == 0
    assert connections > 10
    assert err == [], f"{len(err)} lines, first: {err[:2]}"
