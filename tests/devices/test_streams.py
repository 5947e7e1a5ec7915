import asyncio

import pytest

from hexotica.devices import ByteStream, LinkClosed, stream_pair


async def test_pair_carries_bytes_both_ways_and_merges_pending_writes() -> None:
    a, b = stream_pair()
    assert isinstance(a, ByteStream)
    await a.write(b"\x00abc\x00")
    await a.write(b"def")
    assert await b.read() == b"\x00abc\x00def"
    await b.write(b"x")
    assert await a.read() == b"x"


async def test_a_reader_waits_until_bytes_come() -> None:
    a, b = stream_pair()
    reader = asyncio.ensure_future(b.read())
    await asyncio.sleep(0)
    assert not reader.done()
    await a.write(b"hi")
    assert await asyncio.wait_for(reader, 1.0) == b"hi"


async def test_close_drains_then_raises_link_closed_on_both_ends() -> None:
    a, b = stream_pair()
    await a.write(b"last")
    await a.close()
    assert await b.read() == b"last"
    with pytest.raises(LinkClosed):
        await b.read()
    with pytest.raises(LinkClosed):
        await b.write(b"x")
    with pytest.raises(LinkClosed):
        await a.read()
    await a.close()  # idempotent


async def test_close_wakes_a_waiting_reader() -> None:
    a, b = stream_pair()
    reader = asyncio.ensure_future(b.read())
    await asyncio.sleep(0)
    await a.close()
    with pytest.raises(LinkClosed):
        await asyncio.wait_for(reader, 1.0)
