import asyncio

import pytest

from hexotica.devices import SimBus
from hexotica.node.bus_master import BusMaster
from hexotica.proto import Frame, MoveLeg, ReqStatus, encode
from hexotica.proto.wire import MAX_REPLY_BYTES, LineTiming, turnaround_s
from hexotica.runtime import run_virtual


def test_line_timing_is_the_protocol_arithmetic() -> None:
    t = LineTiming(115200)
    assert t.byte_time == 10 / 115200
    assert t.turnaround == turnaround_s(115200) == 1e-3
    assert t.wire_time(13) == pytest.approx(13 * 10 / 115200, abs=1e-15)
    assert t.exchange(13, 10) == pytest.approx(23 * 10 / 115200 + 1e-3, abs=1e-15)
    assert t.reply_window(13, 0.02) == pytest.approx((13 + MAX_REPLY_BYTES) * 10 / 115200
                                                     + 1e-3 + 0.02, abs=1e-15)
    assert t.reply_deadline(5.0, 13, 0.02) == 5.0 + t.reply_window(13, 0.02)
    assert t.quiet_gap == t.wire_time(MAX_REPLY_BYTES)
    assert LineTiming(9600, 0.025).turnaround == 0.025
    assert LineTiming(9600, bits_per_byte=11).byte_time == 11 / 9600


@pytest.mark.parametrize("kw", [{"baud": 0}, {"baud": float("inf")}, {"baud": float("nan")},
                                {"turnaround": -1e-3}, {"turnaround": float("nan")},
                                {"bits_per_byte": 0}])
def test_line_timing_refuses_what_makes_no_line(kw: dict[str, float]) -> None:
    with pytest.raises(ValueError, match="must"):
        LineTiming(**{"baud": 115200, **kw})  # type: ignore[arg-type]


@pytest.mark.parametrize(("baud", "bits"), [(115200, 10), (9600, 11), (19200, 10)])
def test_the_master_and_the_simulated_line_count_with_one_timing(baud: int, bits: int) -> None:
    bus = SimBus(baud, bits_per_byte=bits)
    m = BusMaster(bus.attach("m"), baud=baud, bits_per_byte=bits, margin=0.003)
    assert m.timing == bus.timing == LineTiming(baud, bits_per_byte=bits)
    assert bus.byte_time == m.byte_time == m.timing.byte_time
    move = len(encode(Frame(addr=1, seq=0, message=MoveLeg(0, 1, 100))))
    assert m.reply_window(move) == m.timing.reply_window(move, 0.003)
    assert m.quiet_gap == m.timing.quiet_gap
    bus.close()


def test_a_frame_on_the_simulated_line_takes_the_timing_s_wire_time() -> None:
    async def main() -> float:
        bus = SimBus(9600, bits_per_byte=11)
        a, b = bus.attach("a"), bus.attach("b")
        wire = encode(Frame(addr=1, seq=0, message=ReqStatus(0)))
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        await a.write(wire)
        await b.read()
        took = loop.time() - t0
        assert took == pytest.approx(bus.timing.wire_time(len(wire)), abs=1e-12)
        bus.close()
        return took

    assert run_virtual(main()) == pytest.approx(11 * 11 / 9600, abs=1e-12)


def test_the_master_benchmark_s_limit_is_the_timing_s_exchange() -> None:
    from hexotica.bench import master

    request = len(encode(Frame(addr=1, seq=0, message=ReqStatus(0))))
    assert 1.0 / LineTiming(115200).exchange(request, MAX_REPLY_BYTES) == master.LIMIT
    assert pytest.approx(277.457, abs=1e-3) == master.LIMIT
