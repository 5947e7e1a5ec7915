import binascii
import json
from pathlib import Path

import pytest
from cobs import cobs

from hexotica.app import cli
from hexotica.bench import bus


def test_hand_built_frames_follow_protocol_md() -> None:
    assert binascii.crc_hqx(b"123456789", 0xFFFF) == 0x29B1
    req = bus.request(7)
    assert req[0] == 0
    assert req[-1] == 0
    assert 0 not in req[1:-1]
    raw = cobs.decode(req[1:-1])
    assert raw[:8] == bytes((0x40, 1, 7, 4, 0x01, 0, 1, 100))
    assert int.from_bytes(raw[-2:], "big") == binascii.crc_hqx(raw[:-2], 0xFFFF)
    assert len(req) == 13
    assert len(bus.ack(7)) == 10
    frames = bus.Frames()
    stream = req + bus.ack(7) + b"\x00\x05junk\x00"
    got = [f for i in range(len(stream)) for f in frames.feed(stream[i : i + 1])]
    assert got == [(0x40, 7), (0x60, 7)]
    assert frames.bad == 1


def test_turnaround_is_the_protocol_default() -> None:
    assert bus.turnaround(115200) == pytest.approx(1e-3)
    assert bus.turnaround(9600) == pytest.approx(3.5 * 10 / 9600)


def test_on_virtual_time_the_bus_reaches_the_wire_time_limit_exactly() -> None:
    r = bus.transaction_rate("virtual", 200)
    assert r["transactions"] == 200
    assert r["of_limit"] == pytest.approx(1.0, abs=1e-9)
    assert r["collisions"] == 0
    assert r["wire_s"] == pytest.approx(23 * 10 / 115200)


def test_bench_command_runs_end_to_end_and_writes_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bus.json"
    argv = ["bench", "bus", "--transactions", "20", "--round-trips", "10", "--json", str(out)]
    assert cli.main(argv) == 0
    results = json.loads(out.read_text())
    for key in ("rate_virtual", "rate_precise", "rate_default"):
        assert results[key]["transactions"] == 20
    for key in ("rtt_hub", "rtt_direct", "rtt_hub_115200"):
        assert results[key]["median_us"] > 0
    # the paced hub cannot beat the wire time of request + ACK
    assert results["rtt_hub_115200"]["median_us"] >= results["rate_virtual"]["wire_s"] * 1e6
    printed = capsys.readouterr().out
    assert "of limit" in printed
    assert "hexotica bus" in printed
