import json
import random
from pathlib import Path

import pytest

from hexotica import cli
from hexotica.bench import bus
from hexotica.proto import Ack, Decoder, Instruction, MoveLeg
from hexotica.proto.wire import LineTiming


def test_the_benchmarked_transaction_is_a_4_byte_move_leg_and_its_ack() -> None:
    frames = Decoder().feed(bus.request(7) + bus.ack(7))
    assert [f.message for f in frames] == [MoveLeg(leg=0, via=1, speed=100),
                                           Ack(Instruction.MOVE_LEG)]
    assert [(f.seq, f.reply) for f in frames] == [(7, False), (7, True)]
    assert (len(bus.request(7)), len(bus.ack(7))) == (13, 10)


def test_the_bench_times_the_line_with_the_protocol_timing() -> None:
    assert bus.TIMING.turnaround == pytest.approx(1e-3)
    assert LineTiming(115200) == bus.TIMING
    assert bus.TIMING.exchange(13, 10) == pytest.approx(23 * 10 / 115200 + 1e-3)


def test_on_virtual_time_the_bus_reaches_the_wire_time_limit_exactly() -> None:
    r = bus.transaction_rate("virtual", 200)
    assert r["transactions"] == 200
    assert r["of_limit"] == pytest.approx(1.0, abs=1e-9)
    assert r["collisions"] == 0
    assert r["wire_s"] == pytest.approx(23 * 10 / 115200)


def test_on_a_late_waking_loop_deadline_writes_keep_the_wire_timeline_handed_ones_lose_it() -> None:
    from hexotica.runtime import run_virtual

    def of_limit(timed: bool) -> dict[str, float]:
        rng = random.Random(0)
        return run_virtual(bus._transactions(300, timed, spin=0.0),
                           wake_latency=lambda: rng.expovariate(1 / 400e-6))

    timed, handed = of_limit(True), of_limit(False)
    # the loop clock's elapsed time includes the last wake's lateness, nothing accumulated
    assert timed["of_limit"] > 0.995
    assert timed["line_pushed_mean_us"] == 0.0
    assert timed["handed_late_mean_us"] > 100
    assert handed["of_limit"] < 0.9
    assert handed["line_pushed_mean_us"] == handed["handed_late_mean_us"]
    assert timed["collisions"] == handed["collisions"] == 0


def test_bench_command_runs_end_to_end_and_writes_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bus.json"
    argv = ["bench", "bus", "--transactions", "20", "--round-trips", "10", "--json", str(out)]
    assert cli.main(argv) == 0
    results = json.loads(out.read_text())
    for key in ("rate_virtual", "rate_precise", "rate_precise_as_handed", "rate_default"):
        assert results[key]["transactions"] == 20
    for key in ("rtt_hub", "rtt_direct", "rtt_hub_115200"):
        assert results[key]["median_us"] > 0
    # the paced hub cannot beat the wire time of request + ACK
    assert results["rtt_hub_115200"]["median_us"] >= results["rate_virtual"]["wire_s"] * 1e6
    printed = capsys.readouterr().out
    assert "of limit" in printed
    assert "hexotica bus" in printed
