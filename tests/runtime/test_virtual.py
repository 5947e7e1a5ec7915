import asyncio
import random
import socket
from typing import Any

import pytest

from hexotica.runtime import VirtualEventLoop, run_virtual, virtual_loop_factory


def test_sleep_jumps_the_clock_to_the_timer_exactly() -> None:
    async def main() -> list[float]:
        loop = asyncio.get_running_loop()
        seen = [loop.time()]
        await asyncio.sleep(3600.0)
        seen.append(loop.time())
        await asyncio.sleep(0.001)
        seen.append(loop.time())
        return seen

    assert run_virtual(main()) == [0.0, 3600.0, 3600.001]


def test_start_sets_the_initial_reading() -> None:
    async def main() -> float:
        await asyncio.sleep(1.5)
        return asyncio.get_running_loop().time()

    assert run_virtual(main(), start=100.0) == 101.5


def test_running_code_costs_no_virtual_time() -> None:
    async def main() -> float:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        sum(range(100_000))
        await asyncio.sleep(0)
        return loop.time() - t0

    assert run_virtual(main()) == 0.0


def test_wait_for_and_timeout_expire_on_virtual_time() -> None:
    async def main() -> tuple[float, float]:
        loop = asyncio.get_running_loop()
        never = asyncio.Event()
        with pytest.raises(TimeoutError):
            await asyncio.wait_for(never.wait(), timeout=2.5)
        after_wait_for = loop.time()
        with pytest.raises(TimeoutError):
            async with asyncio.timeout(0.25):
                await asyncio.sleep(10)
        return after_wait_for, loop.time()

    assert run_virtual(main()) == (2.5, 2.75)


def test_queue_and_event_between_tasks_follow_virtual_time() -> None:
    async def main() -> list[tuple[float, int]]:
        loop = asyncio.get_running_loop()
        queue: asyncio.Queue[int] = asyncio.Queue(maxsize=2)
        finished = asyncio.Event()
        got: list[tuple[float, int]] = []

        async def producer() -> None:
            for i in range(5):
                await asyncio.sleep(0.010)
                await queue.put(i)
            await finished.wait()

        async def consumer() -> None:
            for _ in range(5):
                item = await queue.get()
                got.append((loop.time(), item))
                await asyncio.sleep(0.015)  # slower than the producer: the queue fills
            finished.set()

        async with asyncio.TaskGroup() as tg:
            tg.create_task(producer())
            tg.create_task(consumer())
        return got

    got = run_virtual(main())
    assert [item for _, item in got] == [0, 1, 2, 3, 4]
    assert [t for t, _ in got] == pytest.approx([0.010, 0.025, 0.040, 0.055, 0.070])


def test_streams_over_a_socketpair_are_polled_before_time_jumps() -> None:
    async def main() -> tuple[bytes, float]:
        loop = asyncio.get_running_loop()
        a, b = socket.socketpair()
        reader_a, writer_a = await asyncio.open_connection(sock=a)
        reader_b, writer_b = await asyncio.open_connection(sock=b)

        async def echo() -> None:
            line = await reader_b.readline()
            await asyncio.sleep(0.5)
            writer_b.write(line.upper())
            await writer_b.drain()

        server = asyncio.create_task(echo())
        writer_a.write(b"leg 3 status\n")
        await writer_a.drain()
        reply = await asyncio.wait_for(reader_a.readline(), timeout=5)
        await server
        for w in (writer_a, writer_b):
            w.close()
            await w.wait_closed()
        return reply, loop.time()

    assert run_virtual(main()) == (b"LEG 3 STATUS\n", 0.5)


class _MemoryTransport(asyncio.Transport):
    """One direction of an in-memory pipe: writes land in the peer's StreamReader, soon."""

    def __init__(self, loop: asyncio.AbstractEventLoop, peer: asyncio.StreamReader) -> None:
        super().__init__()
        self._loop = loop
        self._peer = peer
        self._closing = False

    def write(self, data: bytes | bytearray | memoryview) -> None:
        self._loop.call_soon(self._peer.feed_data, bytes(data))

    def is_closing(self) -> bool:
        return self._closing

    def close(self) -> None:
        self._closing = True
        self._loop.call_soon(self._peer.feed_eof)

    def get_extra_info(self, name: str, default: Any = None) -> Any:
        return default


def test_streams_over_an_in_memory_transport_work_with_timeouts() -> None:
    async def main() -> tuple[list[bytes], float]:
        loop = asyncio.get_running_loop()
        inbox = asyncio.StreamReader()
        transport = _MemoryTransport(loop, inbox)
        protocol = asyncio.StreamReaderProtocol(asyncio.StreamReader())
        writer = asyncio.StreamWriter(transport, protocol, None, loop)
        got: list[bytes] = []

        async def talker() -> None:
            for i in range(3):
                await asyncio.sleep(0.1)
                writer.write(b"frame %d\n" % i)
            writer.close()

        talking = asyncio.create_task(talker())
        while line := await asyncio.wait_for(inbox.readline(), timeout=1):
            got.append(line)
        await talking
        return got, loop.time()

    lines, end = run_virtual(main())
    assert lines == [b"frame 0\n", b"frame 1\n", b"frame 2\n"]
    assert end == pytest.approx(0.3)


def _timeline(seed: int) -> list[tuple[float, str, int]]:
    async def main() -> list[tuple[float, str, int]]:
        loop = asyncio.get_running_loop()
        rng = random.Random(seed)
        log: list[tuple[float, str, int]] = []

        async def worker(name: str) -> None:
            for i in range(50):
                await asyncio.sleep(rng.expovariate(1000.0))
                log.append((loop.time(), name, i))

        async with asyncio.TaskGroup() as tg:
            for name in ("a", "b", "c"):
                tg.create_task(worker(name))
        return log

    return run_virtual(main())


def test_same_program_same_timeline() -> None:
    first = _timeline(7)
    assert first == _timeline(7)
    assert first != _timeline(8)


def test_wake_latency_is_added_to_every_jump() -> None:
    async def main() -> list[float]:
        loop = asyncio.get_running_loop()
        seen = []
        for _ in range(3):
            await asyncio.sleep(1.0)
            seen.append(loop.time())
        return seen

    assert run_virtual(main(), wake_latency=lambda: 0.25) == [1.25, 2.5, 3.75]


def test_factory_fits_asyncio_runner_and_counts_jumps() -> None:
    async def main() -> int:
        for _ in range(10):
            await asyncio.sleep(1)
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualEventLoop)
        return loop.jumps

    with asyncio.Runner(loop_factory=virtual_loop_factory) as runner:
        assert runner.run(main()) >= 10
        assert runner.get_loop().time() == 10.0


def test_callbacks_from_other_threads_are_delivered() -> None:
    async def main() -> int:
        return await asyncio.to_thread(lambda: 42)

    assert run_virtual(main()) == 42


def test_a_busy_loop_polls_the_wake_up_pipe_alone_once_in_idle_poll_every() -> None:
    from hexotica.runtime.virtual import IDLE_POLL_EVERY

    iterations = IDLE_POLL_EVERY * 8

    async def scenario() -> tuple[int, int, bool]:
        loop = asyncio.get_running_loop()
        real: Any = getattr(loop, "_selector")._real  # noqa: B009 (the real selector inside)
        polls: list[float | None] = []
        select = real.select

        def counting(timeout: float | None = None) -> Any:
            polls.append(timeout)
            return select(timeout)

        real.select = counting
        for _ in range(iterations):
            await asyncio.sleep(0)  # one loop iteration with a callback ready
        alone = polls.count(0)
        polls.clear()
        a, b = socket.socketpair()
        try:
            seen = asyncio.Event()
            loop.add_reader(a.fileno(), seen.set)
            for _ in range(iterations):
                await asyncio.sleep(0)
            with_fd = polls.count(0)
            b.send(b"x")  # a real descriptor is still seen on a busy loop
            for _ in range(3):
                await asyncio.sleep(0)
            loop.remove_reader(a.fileno())
        finally:
            a.close()
            b.close()
        return alone, with_fd, seen.is_set()

    alone, with_fd, seen = run_virtual(scenario())
    assert alone <= iterations // IDLE_POLL_EVERY + 1
    assert alone * 2 < with_fd  # every iteration polled before
    assert with_fd >= iterations
    assert seen


def test_a_callback_from_another_thread_runs_on_a_busy_loop() -> None:
    import threading

    async def scenario() -> bool:
        loop = asyncio.get_running_loop()
        done = asyncio.Event()
        thread = threading.Thread(target=loop.call_soon_threadsafe, args=(done.set,))
        thread.start()
        thread.join()
        for _ in range(1000):  # busy: a callback ready at every iteration, no wait
            if done.is_set():
                return True
            await asyncio.sleep(0)
        return False

    assert run_virtual(scenario())
