"""``hexotica bench codec``: what a frame costs us, against pymodbus RTU and pymavlink v2.

Theory of operation
-------------------
Everything runs in this process, in one run, on the same seeded traffic, so that ratios mean
something on a noisy machine (absolute microseconds do not travel). Three figures per codec:

* encode: build the wire bytes of a message object that already exists (``encode(frame)``,
  ``FramerRTU.buildFrame(pdu)``, ``MAVLink_message.pack(mav)``);
* decode: one whole frame in, one message object out, through the codec's receiving entry
  point (``Decoder.feed``, ``FramerRTU.handleFrame``, ``MAVLink.parse_buffer``);
* stream: ``--frames`` frames back to back, fed in seeded random chunks of 1..256 bytes,
  with the number of frames recovered. pymodbus's RTU framer assumes one frame per read
  (RTU delimits frames by line silence; fed two at once it keeps the first): its stream is
  the responses a master receives, each split into random chunks of its own.

Each per-frame figure comes from ``--repeat`` passes over the traffic, with the garbage
collector off, timed in slices of about half a millisecond and *interleaved*: a pass times
every slice of every codec's every figure once, in one shuffled order (:class:`_Timer`). Each
slice counts its best pass, and a figure is the sum of its slices. On a shared machine a whole
pass of 100,000 frames rarely escapes every other process's burst, and codecs timed a minute
apart meet different loads; slices of equal duration taken side by side share the same load,
so the ratios compare like with like. The stream figures are one pass each, as before.

Our traffic is the mix the issue names (MOVE_LEG, REQ_STATUS, SND_STATUS, ACK);
pymodbus gets read/write holding-register requests and responses (8-9 byte frames), pymavlink
HEARTBEAT, COMMAND_ACK, ATTITUDE and PARAM_REQUEST_READ. The construct reference codec runs
too, on a fiftieth of the traffic, to show what deriving the fast path buys, and so does the
"C floor": only the C calls a decode cannot avoid (split, COBS, CRC, one struct unpack) and an
encode's (struct, CRC, COBS), on the same frames, to show what is left to Python. Peers that
are not installed (the ``bench`` extra) are skipped and the skip is said.

Targets (issue 10): decode at most 1.5 us per frame and at most 0.3x pymodbus's RTU decode in
the same run; encode at most pymodbus's build. By message, the table says which messages the
decoder interns (their classes have so few valid payloads that every one is cached).
"""

from __future__ import annotations

import argparse
import binascii
import gc
import json
import platform
import random
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, TypeVar

from cobs import cobs

from hexotica.cli.options import check_output, integer, write_output
from hexotica.errors import HexoticaError
from hexotica.proto import (
    Ack,
    Decoder,
    ErrorRecord,
    Frame,
    Instruction,
    MoveLeg,
    ReqStatus,
    Severity,
    SndStatus,
    encode,
    framing,
    reference,
)

T = TypeVar("T")

#: traffic per codec is built up front, three codecs' worth of objects and wire bytes: a
#: million frames is about a gigabyte, the most a benchmark run should ask of this machine
MAX_FRAMES = 1_000_000
#: passes per figure; more only makes "best of" less noisy, and the run longer
MAX_REPEAT = 100
#: how long one timed slice of a figure takes (each slice keeps its best pass): shorter than
#: a scheduler's time slice, so that the best of a few passes usually ran undisturbed
SLICE_SECONDS = 0.0005
#: items timed (three times) per figure, before the passes, to size its slices and warm it up
CALIBRATION_ITEMS = 50
#: issue 10's targets: our decode per frame, and as a fraction of pymodbus's RTU decode
DECODE_TARGET_US = 1.5
DECODE_TARGET_VS_PYMODBUS = 0.3


@dataclass
class Row:
    """One codec's figures, microseconds per frame; None where not measured."""

    codec: str
    encode_us: float | None
    decode_us: float | None
    stream_us: float | None = None
    stream_recovered: int | None = None
    stream_sent: int | None = None
    note: str = ""
    interned: bool | None = None


class _Timer:
    """Times every per-frame figure of a run, interleaved, so that all share the same load.

    A figure is ``op`` over ``items``, cut into slices that each take about
    :data:`SLICE_SECONDS` (from a first timed look at a few items): a slice of one codec takes
    as long as a slice of any other, so none is likelier than another to be preempted. A pass
    times every slice of every figure once, all in one shuffled order; after ``repeat`` passes
    each slice keeps its best time, and a figure is the sum of its slices per item. The garbage
    collector is off while timing.
    """

    def __init__(self, repeat: int, rng: random.Random) -> None:
        self.repeat = repeat
        self.rng = rng
        self._figures: list[tuple[Callable[[Any], object], Sequence[Any], Callable[[float], None]]]
        self._figures = []
        self._after: list[Callable[[], None]] = []

    def add(
        self, op: Callable[[T], object], items: Sequence[T], done: Callable[[float], None]
    ) -> None:
        """Time ``op`` over ``items``; ``done`` gets microseconds per item after :meth:`run`."""
        self._figures.append((op, items, done))

    def after(self, check: Callable[[], None]) -> None:
        """Run ``check`` once everything is timed (e.g. that a decoder decoded every pass)."""
        self._after.append(check)

    def _slices(self, op: Callable[[Any], object], items: Sequence[Any]) -> list[Sequence[Any]]:
        look = items[:CALIBRATION_ITEMS]
        per_item = float("inf")
        for _ in range(3):  # the best of three looks: one that was preempted must not count
            start = time.perf_counter()
            for item in look:
                op(item)
            per_item = min(per_item, (time.perf_counter() - start) / len(look))
        size = max(1, int(SLICE_SECONDS / per_item)) if per_item > 0 else len(items)
        return [items[i : i + size] for i in range(0, len(items), size)]

    def run(self) -> None:
        enabled = gc.isenabled()
        gc.disable()
        try:
            slices = [self._slices(op, items) for op, items, _ in self._figures]
            best = [[float("inf")] * len(s) for s in slices]
            work = [(i, k) for i, s in enumerate(slices) for k in range(len(s))]
            for _ in range(self.repeat):
                self.rng.shuffle(work)
                for i, k in work:
                    op, part = self._figures[i][0], slices[i][k]
                    start = time.perf_counter()
                    for item in part:
                        op(item)
                    best[i][k] = min(best[i][k], time.perf_counter() - start)
        finally:
            if enabled:
                gc.enable()
        for (_, items, done), times in zip(self._figures, best, strict=True):
            done(sum(times) / len(items) * 1e6)
        for check in self._after:
            check()


def _setter(row: Row, name: str) -> Callable[[float], None]:
    return lambda us: setattr(row, name, us)


def _chunks(data: bytes, rng: random.Random, limit: int = 256) -> list[bytes]:
    out, i = [], 0
    while i < len(data):
        n = rng.randint(1, limit)
        out.append(data[i : i + n])
        i += n
    return out


def _stream(feed: Callable[[bytes], int], chunks: list[bytes]) -> tuple[float, int]:
    """Seconds to feed every chunk, and the frames recovered."""
    gc.disable()
    try:
        start = time.perf_counter()
        recovered = 0
        for chunk in chunks:
            recovered += feed(chunk)
        return time.perf_counter() - start, recovered
    finally:
        gc.enable()


def our_traffic(n: int, rng: random.Random) -> list[Frame]:
    """``n`` frames of the issue's mix, fields seeded."""
    r = rng.randrange
    out: list[Frame] = []
    for i in range(n):
        addr, seq = r(1, 256), r(256)
        kind = i % 4
        if kind == 0:
            out.append(Frame(addr, seq, MoveLeg(r(6), r(4), r(256))))
        elif kind == 1:
            out.append(Frame(addr, seq, ReqStatus(r(6))))
        elif kind == 2:
            error = ErrorRecord(r(256), r(6), r(3), Severity(r(4)), bool(r(2)))
            status = SndStatus(r(6), r(4), bool(r(2)), bool(r(2)), error)
            out.append(Frame(addr, seq, status, reply=True))
        else:
            out.append(Frame(addr, seq, Ack(Instruction.MOVE_LEG), reply=True))
    return out


def _floor(wires: list[bytes], timer: _Timer) -> Row:
    """The C calls that no pure-Python codec of this wire format can avoid, per frame."""
    structs = {len(w): struct.Struct(f">{len(cobs.decode(w[1:-1])) - 2}BH") for w in wires}
    raws = [cobs.decode(w[1:-1]) for w in wires]
    packs = [
        (structs[len(w)].pack, structs[len(w)].unpack(r)) for w, r in zip(wires, raws, strict=True)
    ]
    crc, cobs_encode, cobs_decode = binascii.crc_hqx, cobs.encode, cobs.decode

    def encode_floor(item: tuple[Any, tuple[int, ...]]) -> bytes:
        body = item[0](*item[1])[:-2]
        stuffed: bytes = cobs_encode(body + crc(body, 0xFFFF).to_bytes(2, "big"))
        return stuffed

    def decode_floor(wire: bytes) -> object:
        raw = cobs_decode(wire.split(b"\0")[1])
        crc(raw, 0xFFFF)
        return structs[len(wire)].unpack(raw)

    row = Row(
        "C floor (COBS, CRC, struct)",
        None,
        None,
        note="split, COBS, CRC and one struct call alone, on our frames, checking nothing:"
        " what a decode costs above this is Python",
    )
    timer.add(encode_floor, packs, _setter(row, "encode_us"))
    timer.add(decode_floor, wires, _setter(row, "decode_us"))
    return row


def bench_ours(n: int, timer: _Timer, rng: random.Random) -> tuple[Row, Row, Row, dict[str, Row]]:
    frames = our_traffic(n, rng)
    wires = [encode(f) for f in frames]
    decoder = Decoder()
    row = Row("hexotica", None, None)
    timer.add(encode, frames, _setter(row, "encode_us"))
    timer.add(decoder.feed, wires, _setter(row, "decode_us"))

    def all_decoded() -> None:  # a codec that drops its own traffic measures nothing
        stats = decoder.stats
        if stats.total_dropped or stats.invalid or stats.frames < n * timer.repeat:
            raise HexoticaError(
                f"only {stats.frames} of the benchmark frames decoded ({stats.invalid} invalid,"
                f" {stats.total_dropped} dropped)"
            )

    timer.after(all_decoded)
    chunks = _chunks(b"".join(wires), rng)
    stream_decoder = Decoder()
    seconds, got = _stream(lambda c: len(stream_decoder.feed(c)), chunks)
    row.stream_us, row.stream_recovered, row.stream_sent = seconds / n * 1e6, got, n
    by_message: dict[str, Row] = {}
    for kind in (MoveLeg, ReqStatus, SndStatus, Ack):
        fs = [f for f in frames if type(f.message) is kind]
        ws = [encode(f) for f in fs]
        by_message[kind.__name__] = r = Row(
            kind.__name__, None, None, interned=kind in framing.GENERATED.interned
        )
        timer.add(encode, fs, _setter(r, "encode_us"))
        timer.add(Decoder().feed, ws, _setter(r, "decode_us"))
    few = max(1, n // 50)
    pieces = [w[1:-1] for w in wires[:few]]
    slow = Row(
        "hexotica, construct reference",
        None,
        None,
        note=f"{few:,} frames; the codec the fast path is derived from and tested against",
    )
    timer.add(reference.encode, frames[:few], _setter(slow, "encode_us"))
    timer.add(reference.decode_piece, pieces, _setter(slow, "decode_us"))
    return row, slow, _floor(wires, timer), by_message


def bench_pymodbus(n: int, timer: _Timer, rng: random.Random) -> Row:
    from pymodbus.framer import FramerRTU
    from pymodbus.pdu import DecodePDU
    from pymodbus.pdu import register_message as rm

    server, client = FramerRTU(DecodePDU(True)), FramerRTU(DecodePDU(False))
    r = rng.randrange
    pdus: list[tuple[Any, Any]] = []
    for i in range(n):
        dev, address, value = r(1, 248), r(100), r(65536)
        kind = i % 4
        if kind == 0:
            pdus.append(
                (server, rm.ReadHoldingRegistersRequest(address=address, count=2, dev_id=dev))
            )
        elif kind == 1:
            pdus.append(
                (client, rm.ReadHoldingRegistersResponse(registers=[value, r(65536)], dev_id=dev))
            )
        elif kind == 2:
            pdus.append(
                (
                    server,
                    rm.WriteSingleRegisterRequest(address=address, registers=[value], dev_id=dev),
                )
            )
        else:
            pdus.append(
                (
                    client,
                    rm.WriteSingleRegisterResponse(address=address, registers=[value], dev_id=dev),
                )
            )
    wires = [(framer, framer.buildFrame(pdu)) for framer, pdu in pdus]
    # A stream is what one side receives: the master's view, every response. RTU delimits
    # frames by silence, so a read never spans two frames: each one arrives in random chunks.
    responses = [w for framer, w in wires if framer is client]
    chunks = [c for w in responses for c in _chunks(w, rng, limit=len(w))]
    buffer = b""

    def feed(chunk: bytes) -> int:
        nonlocal buffer
        buffer += chunk
        got = 0
        while buffer:
            used, pdu = client.handleFrame(buffer, 0, 0)
            got += pdu is not None
            if not used:
                break
            buffer = buffer[used:]
        return got

    seconds, got = _stream(feed, chunks)
    row = Row(
        "pymodbus RTU framer",
        None,
        None,
        seconds / len(responses) * 1e6,
        got,
        len(responses),
        note="stream: the responses, each in random chunks of its own (RTU frames are"
        " delimited by silence, so no read spans two)",
    )
    timer.add(lambda fp: fp[0].buildFrame(fp[1]), pdus, _setter(row, "encode_us"))
    timer.add(lambda fw: fw[0].handleFrame(fw[1], 0, 0), wires, _setter(row, "decode_us"))
    return row


def bench_pymavlink(n: int, timer: _Timer, rng: random.Random) -> Row:
    from pymavlink.dialects.v20 import common as mavlink

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    r = rng.random
    messages: list[Any] = []
    for i in range(n):
        kind = i % 4
        if kind == 0:
            messages.append(mav.heartbeat_encode(2, 3, 4, 5, 6))
        elif kind == 1:
            messages.append(mav.command_ack_encode(400, 0))
        elif kind == 2:
            messages.append(mav.attitude_encode(i, r(), r(), r(), r(), r(), r()))
        else:
            messages.append(mav.param_request_read_encode(1, 1, b"GAIT_SPEED", -1))
    wires = [m.pack(mav) for m in messages]
    parser = mavlink.MAVLink(None)
    stream_parser = mavlink.MAVLink(None)
    seconds, got = _stream(
        lambda c: len(stream_parser.parse_buffer(c) or ()), _chunks(b"".join(wires), rng)
    )
    row = Row("pymavlink v2", None, None, seconds / n * 1e6, got, n)
    timer.add(lambda m: m.pack(mav), messages, _setter(row, "encode_us"))
    timer.add(parser.parse_buffer, wires, _setter(row, "decode_us"))
    return row


PEERS: dict[str, tuple[str, Callable[[int, _Timer, random.Random], Row]]] = {
    "pymodbus RTU framer": ("pymodbus", bench_pymodbus),
    "pymavlink v2": ("pymavlink", bench_pymavlink),
}


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--frames",
        type=integer(4, MAX_FRAMES),
        default=100_000,
        metavar="N",
        help=f"frames of traffic per codec, 4 (one of each message) to {MAX_FRAMES:,}"
        " (default: 100000)",
    )
    parser.add_argument(
        "--repeat",
        type=integer(1, MAX_REPEAT),
        default=3,
        metavar="R",
        help=f"passes per figure, the best one counts, 1 to {MAX_REPEAT} (default: 3)",
    )
    parser.add_argument(
        "--seed", type=integer(), default=1, metavar="N", help="traffic seed (default: 1)"
    )
    parser.add_argument(
        "--json",
        type=Path,
        default=Path("bench-codec.json"),
        metavar="FILE",
        help="where to write the results as JSON (default: ./bench-codec.json)",
    )


def _ratio(ours: float | None, peer: float | None) -> float | None:
    return None if ours is None or not peer else ours / peer


def measure(
    frames: int, repeat: int, seed: int, progress: Callable[[str], None] = lambda _: None
) -> dict[str, Any]:
    """Run the whole benchmark; the JSON-ready result."""
    import importlib.util

    timer = _Timer(repeat, random.Random(seed))
    progress("hexotica")
    ours, slow, floor, by_message = bench_ours(frames, timer, random.Random(seed))
    peers: list[Row] = []
    skipped = {}
    for name, (module, bench) in PEERS.items():
        if importlib.util.find_spec(module) is None:
            skipped[name] = f"{module} is not installed (pip install -e '.[bench]')"
            continue
        progress(name)
        peers.append(bench(frames, timer, random.Random(seed)))
    progress("every codec, interleaved")
    timer.run()
    rows = [ours, slow, floor, *peers]
    ratios: dict[str, float | None] = {}
    for row in peers:
        key = row.codec.split()[0]
        ratios[f"decode_vs_{key}"] = _ratio(ours.decode_us, row.decode_us)
        ratios[f"encode_vs_{key}"] = _ratio(ours.encode_us, row.encode_us)
        ratios[f"stream_vs_{key}"] = _ratio(ours.stream_us, row.stream_us)
    ratios["decode_vs_construct_reference"] = _ratio(ours.decode_us, slow.decode_us)
    ratios["decode_vs_c_floor"] = _ratio(ours.decode_us, floor.decode_us)
    assert ours.decode_us is not None
    targets = {f"decode_at_most_{DECODE_TARGET_US}_us": ours.decode_us <= DECODE_TARGET_US}
    if "decode_vs_pymodbus" in ratios:
        targets |= {
            f"decode_at_most_{DECODE_TARGET_VS_PYMODBUS}x_pymodbus_rtu": (
                (ratios["decode_vs_pymodbus"] or 2) <= DECODE_TARGET_VS_PYMODBUS
            ),
            "encode_at_most_pymodbus_rtu": (ratios["encode_vs_pymodbus"] or 2) <= 1,
        }
    return {
        "benchmark": "codec",
        "frames": frames,
        "repeat": repeat,
        "slice_ms": SLICE_SECONDS * 1e3,
        "seed": seed,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "unit": "microseconds per frame",
        "rows": [asdict(r) for r in rows],
        "hexotica_by_message": [asdict(r) for r in by_message.values()],
        "skipped": skipped,
        "ratios": ratios,
        "targets": targets,
    }


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def print_result(result: dict[str, Any], console: Any) -> None:
    from rich.table import Table

    table = Table(
        title=f"codec: {result['frames']:,} frames per codec, best of {result['repeat']} per"
        f" {result['slice_ms']} ms slice, interleaved, "
        f"{result['unit']}"
    )
    for col in ("codec", "encode", "decode", "stream", "stream recovered"):
        table.add_column(col, justify="left" if col == "codec" else "right")
    for row in result["rows"]:
        recovered = (
            "-"
            if row["stream_sent"] is None
            else f"{row['stream_recovered']:,}/{row['stream_sent']:,}"
        )
        table.add_row(
            row["codec"],
            _fmt(row["encode_us"]),
            _fmt(row["decode_us"]),
            _fmt(row["stream_us"]),
            recovered,
        )
    console.print(table)
    by = Table(title="hexotica by message")
    for col in ("message", "encode", "decode", "interned"):
        by.add_column(col, justify="left" if col == "message" else "right")
    for row in result["hexotica_by_message"]:
        by.add_row(
            row["codec"],
            _fmt(row["encode_us"]),
            _fmt(row["decode_us"]),
            "yes" if row["interned"] else "no",
        )
    console.print(by)
    for row in result["rows"]:
        if row["note"]:
            console.print(f"  {row['codec']}: {row['note']}")
    for name, why in result["skipped"].items():
        console.print(f"  skipped {name}: {why}")
    for key, value in result["ratios"].items():
        if value is not None:
            console.print(f"  [bold]{key}[/]: {value:.2f}x (ours / theirs, below 1 is faster)")
    for key, met in result["targets"].items():
        console.print(f"  target {key}: {'met' if met else 'NOT met'}")


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import Progress, SpinnerColumn, TextColumn

    check_output(args.json, "--json")
    console = Console()
    with Progress(
        SpinnerColumn(), TextColumn("measuring {task.description}"), console=console, transient=True
    ) as bar:
        task = bar.add_task("", total=None)
        result = measure(
            args.frames, args.repeat, args.seed, lambda name: bar.update(task, description=name)
        )
    print_result(result, console)
    write_output(args.json, json.dumps(result, indent=2) + "\n")
    console.print(f"  wrote {args.json}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """For ``benchmarks/codec.py``: parse ``argv`` like the subcommand and run."""
    from hexotica.cli import BENCHES

    parser = argparse.ArgumentParser(prog="benchmarks/codec.py", description=BENCHES["codec"][1])
    configure(parser)
    return run(parser.parse_args(argv))
