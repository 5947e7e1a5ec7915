import asyncio
import math
import random

import pytest

from hexotica.devices import BusFaults, LinkClosed, SimBus
from hexotica.runtime import run_virtual

BAUD = 115200
BT = 10 / BAUD


async def arrivals(drop: object, n: int) -> list[tuple[float, bytes]]:
    """(time, bytes) of each read until ``n`` bytes came."""
    loop = asyncio.get_running_loop()
    got: list[tuple[float, bytes]] = []
    total = 0
    while total < n:
        data = await drop.read()  # type: ignore[attr-defined]
        got.append((loop.time(), data))
        total += len(data)
    return got


def test_bytes_arrive_after_their_wire_time_exactly_and_queue_back_to_back() -> None:
    async def main() -> None:
        bus = SimBus(BAUD)
        a, b = bus.attach("a"), bus.attach("b")
        t0 = asyncio.get_running_loop().time()
        await a.write(b"\x00" + b"x" * 11 + b"\x00")  # 13 bytes
        await a.write(b"\x00yy\x00")  # queued behind the first: starts at 13 byte times
        got = await arrivals(b, 17)
        assert [d for _, d in got] == [b"\x00" + b"x" * 11 + b"\x00", b"\x00yy\x00"]
        assert got[0][0] - t0 == pytest.approx(13 * BT, abs=1e-12)
        assert got[1][0] - t0 == pytest.approx(17 * BT, abs=1e-12)
        await asyncio.sleep(1.0)
        # a write after a quiet gap starts when it is made, not when the last one ended
        t1 = asyncio.get_running_loop().time()
        await b.write(b"abc")
        (when, data), = await arrivals(a, 3)
        assert data == b"abc"
        assert when - t1 == pytest.approx(3 * BT, abs=1e-12)
        assert bus.stats.bytes_sent == 20
        assert bus.stats.frames == 2
        assert bus.stats.busy_time == pytest.approx(20 * BT)
        assert bus.stats.utilisation == pytest.approx(20 * BT / bus.stats.elapsed)
        assert bus.stats.collisions == 0

    run_virtual(main())


def test_every_drop_hears_every_byte_and_its_own_only_with_echo() -> None:
    async def main(echo: bool) -> dict[str, int]:
        bus = SimBus(BAUD, echo=echo)
        drops = [bus.attach(n) for n in ("m", "s1", "s2")]
        await drops[0].write(b"hello")
        await asyncio.sleep(1.0)
        return {d.name: d.bytes_received for d in drops}

    assert run_virtual(main(False)) == {"m": 0, "s1": 5, "s2": 5}
    assert run_virtual(main(True)) == {"m": 5, "s1": 5, "s2": 5}


def test_a_collision_corrupts_what_both_senders_put_on_the_line() -> None:
    async def main() -> None:
        bus = SimBus(BAUD, echo=True, rng=random.Random(3))
        a, b, c = bus.attach("a"), bus.attach("b"), bus.attach("c")
        sent_a, sent_b = bytes(range(1, 11)), bytes(range(101, 111))
        await a.write(sent_a)
        await asyncio.sleep(4.5 * BT)  # b starts talking in the middle of a's 5th byte
        await b.write(sent_b)
        heard = b"".join(d for _, d in await arrivals(c, 20))
        heard_a, heard_b = heard[:10], heard[10:]
        # a's bytes 4..9 overlap b's bytes 0..5 (b starts at 4.5 byte times, a ends at 10)
        assert heard_a[:4] == sent_a[:4]
        assert heard_b[6:] == sent_b[6:]
        assert heard_a[4:] != sent_a[4:]
        assert heard_b[:6] != sent_b[:6]
        # the senders hear the same garbled line (that is how they could detect it)
        assert b"".join(d for _, d in await arrivals(a, 20)) == heard
        assert bus.stats.collisions == 1
        assert bus.stats.collided_bytes == 12

    run_virtual(main())


def test_back_to_back_turns_of_different_drops_do_not_collide() -> None:
    async def main() -> None:
        bus = SimBus(BAUD)
        m, s = bus.attach("m"), bus.attach("s")
        await m.write(b"req")
        assert await s.read() == b"req"  # at the end of the last stop bit
        await s.write(b"ack")  # no turnaround at all: still no overlap
        assert await m.read() == b"ack"
        assert bus.stats.collisions == 0

    run_virtual(main())


def test_fault_statistics_match_the_configured_rates_for_a_seed() -> None:
    faults = BusFaults(ber=1e-3, drop=2e-3, garbage=50.0, garbage_len=4)

    async def main() -> tuple[int, int, int, float]:
        bus = SimBus(BAUD, faults=faults, rng=random.Random(11))
        tx = bus.attach("tx")
        bus.attach("rx")
        for _ in range(1000):  # 1000 x 100 bytes, spaced so that garbage rarely collides
            await tx.write(bytes(range(100)))
            await asyncio.sleep(0.01)
        st = bus.stats
        return st.bit_errors, st.dropped_bytes, st.garbage_bursts, st.elapsed

    bits, dropped, garbage, elapsed = run_virtual(main())
    n_bytes = 100_000
    # the counts are Poisson-like: allow 4 sigma around the configured rate
    for count, expected in ((bits, 8 * n_bytes * 1e-3), (dropped, n_bytes * 2e-3),
                            (garbage, 50.0 * elapsed)):
        assert abs(count - expected) < 4 * math.sqrt(expected), (count, expected)
    assert run_virtual(main()) == (bits, dropped, garbage, elapsed)  # the seed replays


def test_bit_errors_and_drops_change_what_receivers_get() -> None:
    async def main() -> bytes:
        bus = SimBus(BAUD, faults=BusFaults(ber=0.01, drop=0.01), rng=random.Random(5))
        tx, rx = bus.attach("tx"), bus.attach("rx")
        await tx.write(bytes(1000))
        await asyncio.sleep(1.0)
        got = await rx.read()
        st = bus.stats
        assert len(got) == 1000 - st.dropped_bytes
        flipped = sum(bin(x).count("1") for x in got)
        assert 0 < flipped <= st.bit_errors
        return got

    assert run_virtual(main()) == run_virtual(main())


def test_latency_delays_deliveries_without_reordering() -> None:
    async def main() -> None:
        bus = SimBus(BAUD, faults=BusFaults(latency=0.002, jitter=0.001), rng=random.Random(2))
        tx, rx = bus.attach("tx"), bus.attach("rx")
        t0 = asyncio.get_running_loop().time()
        for i in range(50):
            await tx.write(bytes([i]))
        got = await arrivals(rx, 50)
        assert b"".join(d for _, d in got) == bytes(range(50))
        assert got[0][0] - t0 >= BT + 0.002

    run_virtual(main())


def test_a_silenced_drop_neither_drives_nor_hears_the_line_until_it_comes_back() -> None:
    async def main() -> None:
        bus = SimBus(BAUD)
        m, s = bus.attach("m"), bus.attach("s")
        bus.silence("s")
        await s.write(b"lost")
        await m.write(b"unheard")
        await asyncio.sleep(0.01)
        assert m.bytes_received == 0
        assert s.bytes_received == 0
        assert bus.stats.silenced_bytes == 4
        bus.silence("s", False)
        await m.write(b"back")
        assert await s.read() == b"back"

    run_virtual(main())


def test_random_silences_come_and_go_at_the_configured_rate() -> None:
    async def main() -> tuple[int, int]:
        faults = BusFaults(silence=2.0, silence_time=0.1)
        bus = SimBus(BAUD, faults=faults, rng=random.Random(8))
        m, s = bus.attach("m"), bus.attach("s")
        for _ in range(2000):
            await m.write(b"x")
            await asyncio.sleep(0.01)
        return bus.stats.silences, s.bytes_received

    silences, heard = run_virtual(main())
    # both drops: 20 s at 2/s, each episode ~0.1 s of a ~0.6 s cycle, so ~33 episodes each,
    # and a byte gets through when neither is silent: (5/6)^2 of 2000
    expected = 2 * 20 / (1 / 2.0 + 0.1)
    assert abs(silences - expected) < 4 * math.sqrt(expected)
    assert abs(heard - 2000 * (5 / 6) ** 2) < 250


def test_closed_drops_and_buses_raise_link_closed() -> None:
    async def main() -> None:
        bus = SimBus(BAUD)
        a, b = bus.attach("a"), bus.attach("b")
        await a.close()
        with pytest.raises(LinkClosed):
            await a.write(b"x")
        reader = asyncio.ensure_future(b.read())
        await asyncio.sleep(0)
        bus.close()
        with pytest.raises(LinkClosed):
            await reader
        with pytest.raises(LinkClosed):
            bus.attach("c")

    run_virtual(main())


@pytest.mark.parametrize(
    ("baud", "spin"), [(math.inf, 0.0), (math.nan, 0.0), (0.0, 0.0), (BAUD, math.nan), (BAUD, -1.0)]
)
def test_a_bus_refuses_a_non_finite_baud_rate_or_spin(baud: float, spin: float) -> None:
    # an infinite baud rate makes every byte take no time at all
    with pytest.raises(ValueError, match="must be"):
        SimBus(baud, spin=spin)


def test_faults_parse_from_the_command_line_form() -> None:
    f = BusFaults.parse("ber=1e-5, drop=0.001,garbage=2,garbage_len=3,latency=0.002")
    assert f == BusFaults(ber=1e-5, drop=0.001, garbage=2.0, garbage_len=3, latency=0.002)
    assert BusFaults.parse(str(f)) == f
    assert str(BusFaults()) == "none"
    with pytest.raises(ValueError, match="NAME=VALUE"):
        BusFaults.parse("noise=3")
    with pytest.raises(ValueError, match="not a number"):
        BusFaults.parse("ber=lots")
    with pytest.raises(ValueError, match="probability"):
        BusFaults.parse("ber=2")


@pytest.mark.parametrize("name", ["garbage", "latency", "jitter", "silence", "silence_time"])
@pytest.mark.parametrize("value", ["inf", "nan", "-inf"])
def test_fault_rates_and_times_must_be_finite(name: str, value: str) -> None:
    # garbage=inf made the line's virtual time stand still (the walk hung, the hub spun a core)
    with pytest.raises(ValueError, match=f"fault {name}.*finite"):
        BusFaults.parse(f"{name}={value}")


@pytest.mark.parametrize("spec", ["ber=nan", "drop=nan", "ber=inf", "drop=-1e-9"])
def test_fault_probabilities_must_be_in_0_1(spec: str) -> None:
    with pytest.raises(ValueError, match=r"probability 0\.\.1"):
        BusFaults.parse(spec)


def test_rx_time_is_the_line_time_of_the_last_stop_bit_even_with_latency() -> None:
    async def main() -> None:
        bus = SimBus(BAUD, faults=BusFaults(latency=0.005))
        a, b = bus.attach("a"), bus.attach("b")
        t0 = asyncio.get_running_loop().time()
        await a.write(b"12345")
        await b.read()
        assert b.rx_time - t0 == pytest.approx(5 * BT, abs=1e-12)
        assert asyncio.get_running_loop().time() - t0 == pytest.approx(5 * BT + 0.005)

    run_virtual(main())


async def test_a_spinning_bus_on_a_real_loop_never_delivers_early() -> None:
    bus = SimBus(BAUD, spin=200e-6)
    a, b = bus.attach("a"), bus.attach("b")
    loop = asyncio.get_running_loop()
    for i in range(5):
        await a.write(bytes([i]) * 3)
        assert await asyncio.wait_for(b.read(), 5.0) == bytes([i]) * 3
        assert loop.time() >= b.rx_time
    bus.close()


def test_echo_suppression_on_a_two_wire_drop_leaves_only_the_others() -> None:
    from hexotica.devices import EchoSuppressed

    async def main() -> None:
        bus = SimBus(BAUD, echo=True)
        master = EchoSuppressed(bus.attach("m"))
        slave = bus.attach("s")
        await master.write(b"\x00request\x00")
        assert await slave.read() == b"\x00request\x00"
        await slave.write(b"\x00reply\x00")
        assert await master.read() == b"\x00reply\x00"  # its own echo came first, stripped
        assert master.echo.stripped == 9

    run_virtual(main())


def test_bursts_that_touch_within_float_rounding_share_no_byte_and_do_not_collide() -> None:
    async def main() -> None:
        bus = SimBus(BAUD)
        m, s = bus.attach("m"), bus.attach("s")
        loop = asyncio.get_running_loop()
        await m.write(b"req")
        end = loop.time() + 3 * bus.byte_time
        # A timer fired a hair before the request's last stop bit (asyncio runs timers up to
        # its clock resolution early): the reply starts 1e-12 s too soon.
        await asyncio.sleep(end - loop.time() - 1e-12)
        await s.write(b"ack")
        assert await s.read() == b"req"
        assert await m.read() == b"ack"
        assert bus.stats.collisions == 0
        assert bus.stats.collided_bytes == 0

    run_virtual(main())


def test_echo_suppression_on_a_line_that_does_not_echo_hears_the_whole_reply() -> None:
    from hexotica.devices import EchoSuppressed

    async def main() -> None:
        bus = SimBus(BAUD, echo=False)  # docs/devices.md: --echo works without echo too
        master = EchoSuppressed(bus.attach("m"))
        slave = bus.attach("s")
        for _ in range(3):
            await master.write(b"\x00request\x00")
            assert await slave.read() == b"\x00request\x00"
            await slave.write(b"\x00reply\x00")  # shares "\x00re" with the request
            assert await master.read() == b"\x00reply\x00"
        assert master.echo.stripped == 0

    run_virtual(main())


def test_garbage_beyond_the_line_capacity_saturates_it_instead_of_queueing() -> None:
    from hexotica.devices.simbus import GARBAGE_BACKLOG

    async def main() -> None:
        bus = SimBus(BAUD, faults=BusFaults(garbage=1e5))  # about 40x what 115200 baud carries
        listener = bus.attach("listener")
        bus.time()  # the noise starts when the bus first sees its loop
        await asyncio.sleep(0.2)
        now = bus.time()
        st = bus.stats
        assert st.garbage_absorbed > 0.5 * st.garbage_bursts  # most of it found the line full
        assert bus._garbage_end <= now + (GARBAGE_BACKLOG + 8) * bus.byte_time
        assert len(bus._pending) <= GARBAGE_BACKLOG
        assert st.busy_time <= st.elapsed + (GARBAGE_BACKLOG + 8) * bus.byte_time
        assert listener.bytes_received > 0.9 * 0.2 / bus.byte_time - GARBAGE_BACKLOG
        bus.close()

    run_virtual(main())


def test_garbage_the_line_can_carry_is_never_absorbed() -> None:
    async def main() -> None:
        bus = SimBus(BAUD, faults=BusFaults(garbage=500.0), rng=random.Random(1))
        bus.attach("listener")
        bus.time()
        await asyncio.sleep(20.0)
        assert bus.stats.garbage_bursts > 9000
        assert bus.stats.garbage_absorbed == 0
        bus.close()

    run_virtual(main())


def test_a_drop_that_leaves_stops_driving_the_line_after_its_current_byte() -> None:
    async def main() -> None:
        bus = SimBus(BAUD)
        talker, other, listener = bus.attach("talker"), bus.attach("other"), bus.attach("l")
        await talker.write(b"\x55" * 100)
        await talker.write(b"\x55" * 1000)  # queued behind the first on its UART
        await asyncio.sleep(10.5 * bus.byte_time)  # in the middle of the 11th byte
        await talker.close()
        await asyncio.sleep(bus.byte_time)  # the 11th byte ends; then the line is free
        await other.write(b"\x00QUIT\x00")
        await asyncio.sleep(20 * bus.byte_time)
        heard = b""
        while len(heard) < 11 + 6:
            heard += await listener.read()
        assert heard == b"\x55" * 11 + b"\x00QUIT\x00"
        assert bus.stats.collisions == 0
        bus.close()

    run_virtual(main())


# -- timed writes (Drop.write_at) --------------------------------------------------------

LATE = 2e-3  # every clock jump of the loops below wakes this late: a loaded machine


def test_a_timed_write_is_held_until_its_deadline_and_takes_its_wire_time() -> None:
    async def main() -> None:
        bus = SimBus(BAUD)
        a, b = bus.attach("a"), bus.attach("b")
        t0 = asyncio.get_running_loop().time()
        await a.write_at(b"abcd", t0 + 1e-3)
        (when, data), = await arrivals(b, 4)
        assert data == b"abcd"
        assert when - t0 == pytest.approx(1e-3 + 4 * BT, abs=1e-12)
        assert b.rx_time == pytest.approx(when, abs=1e-12)
        # a second timed write behind one still being sent queues behind it
        t1 = asyncio.get_running_loop().time()
        await a.write_at(b"ab", t1)
        await a.write_at(b"cd", t1)
        got = await arrivals(b, 4)
        assert got[-1][0] - t1 == pytest.approx(4 * BT, abs=1e-12)

    run_virtual(main())


def _reply_line_time(timed: bool, late: float) -> float:
    """A request, and a reply a turnaround after it, on a loop whose every wake is ``late``:
    from the request's last stop bit to the reply's, in line time."""
    async def main() -> float:
        bus = SimBus(BAUD)
        m, s = bus.attach("m"), bus.attach("s")
        await m.write(b"\x00req\x00")
        assert await s.read() == b"\x00req\x00"
        assert s.rx_lateness == pytest.approx(late)
        deadline = s.rx_time + 1e-3
        if timed:
            await s.write_at(b"\x00ack\x00", deadline)
        else:
            await asyncio.sleep(deadline - asyncio.get_running_loop().time())
            await s.write(b"\x00ack\x00")
        assert await m.read() == b"\x00ack\x00"
        return m.rx_time - s.rx_time

    return run_virtual(main(), wake_latency=lambda: late)


@pytest.mark.parametrize("late", [0.5e-3, LATE])
def test_a_late_wake_up_does_not_push_a_timed_reply_on_the_line(late: float) -> None:
    assert _reply_line_time(True, late) == pytest.approx(1e-3 + 5 * BT, abs=1e-12)
    # the same reply written when the late code gets to it is pushed by the lateness
    assert _reply_line_time(False, late) > 1e-3 + 5 * BT + 0.4e-3


@pytest.mark.parametrize("late", [0.0, LATE])
def test_a_timed_write_pays_for_the_code_s_own_time_after_its_bytes_came(late: float) -> None:
    async def main() -> float:
        bus = SimBus(BAUD)
        m, s = bus.attach("m"), bus.attach("s")
        await m.write(b"req")
        await s.read()
        await asyncio.sleep(3e-3)  # the slave's work, longer than its turnaround
        # the delivery's lateness is not the slave's; the sleep's is (it is the code's)
        assert s.line_now() == pytest.approx(s.rx_time + 3e-3 + late, abs=1e-12)
        await s.write_at(b"ack", s.rx_time + 1e-3)
        await m.read()
        return m.rx_time - s.rx_time

    assert run_virtual(main(), wake_latency=lambda: late) == \
        pytest.approx(3e-3 + late + 3 * BT, abs=1e-12)


def test_a_timed_write_into_the_past_collides_with_a_burst_not_delivered_yet() -> None:
    async def main() -> None:
        bus = SimBus(BAUD, rng=random.Random(1))
        a, b, c = bus.attach("a"), bus.attach("b"), bus.attach("c")
        await a.write(b"x")
        await b.read()
        await c.read()  # both were handed the byte LATE late: their code is at line time BT
        assert b.line_now() == pytest.approx(BT, abs=1e-12)
        await c.write_at(bytes(range(1, 6)), c.rx_time)  # [BT, 6 BT): ended in real time,
        await b.write_at(bytes(range(11, 16)), b.rx_time + 2 * BT)  # not delivered; [3, 8) BT
        heard = b"".join(d for _, d in await arrivals(a, 10))
        assert bus.stats.collisions == 1
        assert heard[:2] == bytes(range(1, 3))  # c's bytes before b started are intact
        assert heard[2:5] != bytes(range(3, 6))
        assert heard[5:7] != bytes(range(11, 13))

    run_virtual(main(), wake_latency=lambda: LATE)


def test_a_timed_write_never_starts_before_a_burst_already_delivered_ends() -> None:
    lateness = iter([5e-3])  # the first wake 5 ms late, the others on time

    async def main() -> None:
        bus = SimBus(BAUD)
        a, b, c = bus.attach("a"), bus.attach("b"), bus.attach("c")
        await a.write(b"x")
        await c.read()
        bus.silence("c")
        await a.write(b"yyy")  # c does not hear it: its code stays at line time BT
        assert await b.read() + await b.read() == b"xyyy"
        heard_yyy = b.rx_time
        bus.silence("c", False)
        assert c.line_now() < heard_yyy
        await c.write_at(b"zz", c.rx_time)
        assert await b.read() == b"zz"
        # after what the line already delivered, in line order
        assert b.rx_time == pytest.approx(heard_yyy + 2 * BT, abs=1e-12)
        assert bus.stats.collisions == 0

    run_virtual(main(), wake_latency=lambda: next(lateness, 0.0))


def test_injected_latency_is_not_lateness_a_timed_write_would_skip() -> None:
    async def main() -> None:
        bus = SimBus(BAUD, faults=BusFaults(latency=2e-3))
        m, s = bus.attach("m"), bus.attach("s")
        await m.write(b"req")
        await s.read()
        assert s.rx_lateness == 0.0
        assert s.line_now() == pytest.approx(s.rx_time + 2e-3, abs=1e-12)

    run_virtual(main())
