import asyncio
import os
import tty

import pytest

from hexotica.devices import LinkClosed, SerialPortError, open_serial
from hexotica.devices.streams import EchoFilter


async def read_exactly(stream: object, n: int) -> bytes:
    got = b""
    while len(got) < n:
        got += await asyncio.wait_for(stream.read(), 5.0)  # type: ignore[attr-defined]
    return got


@pytest.mark.parametrize(
    ("port", "reason"),
    [
        ("/dev/ttyUSB-hexotica-none", "No such file or directory"),
        ("/dev/null", "Inappropriate ioctl for device"),
        ("nosuch://x", "invalid URL, protocol 'nosuch' not known"),
    ],
)
def test_a_port_that_cannot_be_opened_gives_one_line_naming_port_and_reason(
    port: str, reason: str
) -> None:
    with pytest.raises(SerialPortError) as exc:
        open_serial(port, 115200)
    message = str(exc.value)
    assert message == f"cannot open {port}: {reason}"
    assert "\n" not in message


def test_a_refused_socket_url_names_the_url() -> None:
    expected = r"^cannot open socket://127\.0\.0\.1:1: Connection refused$"
    with pytest.raises(SerialPortError, match=expected):
        open_serial("socket://127.0.0.1:1", 115200)


@pytest.mark.parametrize(
    "url",
    ["socket://", "socket://127.0.0.1:99999", "socket://127.0.0.1:0", "socket://host",
     "socket://127.0.0.1:abc", "rfc2217://", "socket://:80"],
)
def test_a_socket_url_without_host_and_port_says_what_is_expected(url: str) -> None:
    with pytest.raises(SerialPortError) as exc:
        open_serial(url, 115200)
    scheme = url.partition(":")[0]
    rest = url.partition("://")[2]
    assert str(exc.value) == (
        f"cannot open {url}: expected {scheme}://HOST:PORT with PORT 1..65535, got {rest!r}"
    )


def test_a_bad_baud_rate_is_a_port_error() -> None:
    with pytest.raises(SerialPortError, match="baud rate 0"):
        open_serial("loop://", 0)


async def test_loop_url_returns_what_is_written_unless_echo_is_suppressed() -> None:
    plain = open_serial("loop://", 115200)
    await plain.write(b"\x00abc\x00")
    assert await read_exactly(plain, 5) == b"\x00abc\x00"
    await plain.close()
    with pytest.raises(LinkClosed):
        await plain.read()

    quiet = open_serial("loop://", 115200, echo=True)
    await quiet.write(b"\x00abc\x00")
    quiet.port.write(b"reply")  # what another drop would put on the line after our frame
    assert await read_exactly(quiet, 5) == b"reply"
    assert quiet.echo is not None
    assert quiet.echo.stripped == 5
    await quiet.close()


async def test_pty_carries_bytes_both_ways_and_rs485_falls_back_where_unsupported() -> None:
    master, slave = os.openpty()
    tty.setraw(master)
    try:
        stream = open_serial(os.ttyname(slave), 115200, rs485=True)
        assert stream.rs485 is False  # a pty has no RS-485 driver mode
        await stream.write(b"\x00ping\x00")
        loop = asyncio.get_running_loop()
        got = b""
        while len(got) < 6:
            got += await asyncio.wait_for(loop.run_in_executor(None, os.read, master, 64), 5.0)
        assert got == b"\x00ping\x00"
        os.write(master, b"pong")
        assert await read_exactly(stream, 4) == b"pong"
        await stream.close()
    finally:
        os.close(master)
        os.close(slave)


async def test_socket_url_talks_to_a_tcp_peer_and_reports_its_loss() -> None:
    received: asyncio.Queue[bytes] = asyncio.Queue()
    writers: list[asyncio.StreamWriter] = []

    async def handle(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        writers.append(writer)
        received.put_nowait(await reader.read(100))
        writer.write(b"ack")
        await writer.drain()

    server = await asyncio.start_server(handle, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    stream = open_serial(f"socket://127.0.0.1:{port}", 115200)
    await stream.write(b"req")
    assert await asyncio.wait_for(received.get(), 5.0) == b"req"
    assert await read_exactly(stream, 3) == b"ack"
    writers[0].close()
    server.close()
    await server.wait_closed()
    with pytest.raises((LinkClosed, SerialPortError)):
        await asyncio.wait_for(stream.read(), 5.0)
    await stream.close()


def test_echo_filter_strips_only_a_matching_prefix() -> None:
    f = EchoFilter()
    f.sent(b"abc")
    assert f.strip(b"ab") == b""
    assert f.strip(b"cX") == b"X"
    f.sent(b"def")
    assert f.strip(b"dZf") == b"dZf"  # a garbled echo ends the expectation, nothing is lost
    assert f.mismatches == 1
    assert f.strip(b"ef") == b"ef"
    f.sent(b"ghi")
    assert f.strip(b"g") == b""  # held: it may be the echo
    assert f.strip(b"X") == b"gX"  # it was not
    assert f.stripped == 3


def test_echo_filter_on_a_line_that_does_not_echo_delivers_every_reply_whole() -> None:
    from hexotica.proto import Ack, Decoder, Frame, Instruction, MoveLeg, encode

    f = EchoFilter()
    decoder = Decoder()
    for seq in range(5):
        f.sent(encode(Frame(1, seq, MoveLeg(0, 1, 50))))
        reply = encode(Frame(1, seq, Ack(Instruction.MOVE_LEG), reply=True))
        got = f.strip(reply[:1]) + f.strip(reply[1:])  # the delimiter first, as a UART may
        assert got == reply
        assert [fr.seq for fr in decoder.feed(got)] == [seq]
    assert f.stripped == 0


def test_echo_filter_strips_an_echo_that_comes_back_in_pieces() -> None:
    from hexotica.proto import Frame, MoveLeg, encode

    f = EchoFilter()
    request = encode(Frame(1, 3, MoveLeg(0, 1, 50)))
    f.sent(request)
    assert f.strip(request[:4]) == b""
    assert f.strip(request[4:] + b"\x00reply") == b"\x00reply"
    assert f.stripped == len(request)
    assert f.mismatches == 0
