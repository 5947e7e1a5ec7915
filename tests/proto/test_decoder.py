"""The streaming decoder against the known failures of peer framers."""

from __future__ import annotations

import binascii
import random
import sys
from collections.abc import Callable, Iterator
from itertools import pairwise
from pathlib import Path

import pytest
from cobs import cobs
from hypothesis import given
from hypothesis import strategies as st

from hexotica.proto import (
    MAX_WIRE_RUN,
    Decoder,
    DropReason,
    Frame,
    Invalid,
    NakReason,
    Quit,
    encode,
    framing,
)
from tests.proto.strategies import frames, garbage

frame_lists = st.lists(frames, min_size=1, max_size=6)


def feed_all(chunks: list[bytes], decoder: Decoder | None = None) -> tuple[list[Frame], Decoder]:
    d = decoder or Decoder()
    out: list[Frame] = []
    for c in chunks:
        out += d.feed(c)
    return out, d


def cut(data: bytes, points: list[int]) -> list[bytes]:
    bounds = [0, *sorted(p % (len(data) + 1) for p in points), len(data)]
    return [data[a:b] for a, b in pairwise(bounds)]


def is_subsequence(small: list[Frame], big: list[Frame]) -> bool:
    it = iter(big)
    return all(any(x == y for y in it) for x in small)


@given(frame_lists, st.lists(garbage, max_size=6), st.lists(st.integers(0, 10_000), max_size=30))
def test_same_frames_and_counters_however_the_stream_is_split(
    fs: list[Frame], junk: list[bytes], points: list[int]
) -> None:
    stream = b"".join(encode(f) + (junk[i] if i < len(junk) else b"") for i, f in enumerate(fs))
    whole, d_whole = feed_all([stream])
    parts, d_parts = feed_all(cut(stream, points))
    single, d_single = feed_all([bytes([b]) for b in stream])
    with_empties, d_empty = feed_all([x for c in cut(stream, points) for x in (b"", c, b"")])
    assert whole == parts == single == with_empties
    assert d_whole.stats == d_parts.stats == d_single.stats == d_empty.stats
    assert d_whole.buffered == d_parts.buffered == d_single.buffered


@given(frame_lists, st.lists(garbage, min_size=1, max_size=8))
def test_garbage_before_between_and_after_never_loses_an_intact_frame(
    fs: list[Frame], junk: list[bytes]
) -> None:
    stream = junk[0]
    for i, f in enumerate(fs):
        stream += encode(f) + junk[(i + 1) % len(junk)]
    out, _ = feed_all([stream + b"\0"])
    assert is_subsequence(fs, out)


@given(frames, frames, frames, st.data())
def test_damaging_one_frame_never_loses_its_neighbours(
    a: Frame, b: Frame, c: Frame, data: st.DataObject
) -> None:
    wb = bytearray(encode(b))
    i = data.draw(st.integers(0, len(wb) - 1), label="position")
    op = data.draw(st.sampled_from(["overwrite", "drop", "insert"]))
    if op == "overwrite":
        wb[i] = data.draw(st.integers(0, 255))
    elif op == "drop":
        del wb[i]
    else:
        wb.insert(i, data.draw(st.integers(0, 255)))
    out, _ = feed_all([encode(a) + bytes(wb) + encode(c)])
    assert out in ([a, c], [a, b, c])


@given(frames)
def test_every_single_bit_flip_is_rejected_or_yields_the_original(frame: Frame) -> None:
    wire = encode(frame)
    for bit in range(len(wire) * 8):
        damaged = bytearray(wire)
        damaged[bit // 8] ^= 1 << (bit % 8)
        out, _ = feed_all([bytes(damaged) + b"\0"])
        assert out in ([], [frame]), bit


@given(frames, st.data())
def test_truncated_frames_are_rejected(frame: Frame, data: st.DataObject) -> None:
    wire = encode(frame)
    keep = data.draw(st.integers(1, len(wire) - 2))
    out, d = feed_all([wire[:keep] + b"\0"])
    assert out == []
    assert d.stats.total_dropped == (1 if keep > 1 else 0)


@given(frames, st.integers(1, 255))
def test_a_byte_appended_before_the_delimiter_is_rejected(frame: Frame, extra: int) -> None:
    wire = encode(frame)
    out, d = feed_all([wire[:-1] + bytes([extra]) + b"\0"])
    assert out == []
    assert d.stats.total_dropped == 1


@given(frames, frames)
def test_two_frames_without_the_delimiter_between_them_are_rejected(a: Frame, b: Frame) -> None:
    joined = encode(a)[:-1] + encode(b)[1:]
    out, d = feed_all([joined])
    assert out == []
    assert d.stats.total_dropped == 1
    # and with only one of the two zeros between them, both still arrive
    assert feed_all([encode(a)[:-1] + encode(b)])[0] == [a, b]


@given(
    st.lists(garbage | frames.map(encode), max_size=20), st.lists(st.integers(0, 5000), max_size=20)
)
def test_the_buffer_stays_bounded_on_any_stream(parts: list[bytes], points: list[int]) -> None:
    d = Decoder()
    for chunk in cut(b"".join(parts), points):
        d.feed(chunk)
        assert d.buffered <= MAX_WIRE_RUN


def test_an_overlong_run_is_counted_once_and_discarded_to_the_next_delimiter() -> None:
    quit_ = Frame(1, 0, Quit())
    d = Decoder()
    out: list[Frame] = []
    for _ in range(1000):
        out += d.feed(b"\x01" * 7)
    assert d.buffered == 0
    out += d.feed(encode(quit_))
    assert out == [quit_]
    assert d.stats.dropped[DropReason.OVERFLOW] == 1
    assert d.stats.frames == 1


def test_counters_by_reason_and_invalid_messages() -> None:
    d = Decoder()
    ok = encode(Frame(1, 0, Quit()))
    bad_crc = bytearray(ok)
    bad_crc[-2] ^= 0xFF
    raw = b"\x40\x01\x00\x01\x09"  # unknown instruction 9: framed fine, message invalid
    unknown = b"\0" + cobs.encode(raw + binascii.crc_hqx(raw, 0xFFFF).to_bytes(2, "big")) + b"\0"
    out = d.feed(ok + bytes(bad_crc) + unknown + b"\x05\x01\0" + ok)
    assert [f.message for f in out] == [Quit(), Invalid(9, NakReason(1)), Quit()]
    assert d.stats.frames == 2
    assert d.stats.invalid == 1
    assert d.stats.dropped[DropReason.CRC] == 1
    assert d.stats.dropped[DropReason.COBS] == 1
    assert d.stats.total_dropped == 2


def test_feed_accepts_bytearray_and_memoryview() -> None:
    wire = encode(Frame(1, 0, Quit()))
    assert (
        Decoder().feed(bytearray(wire)) == Decoder().feed(memoryview(wire)) == [Frame(1, 0, Quit())]
    )


# --- linear work ---------------------------------------------------------------------------

PROTO = str(Path(framing.__file__).parent)


class WorkMeter:
    """The decoder's work, counted: Python bytecodes executed in hexotica/proto, plus the bytes
    handed to the C helpers whose cost grows with their input (COBS, CRC). ``bytes.split`` and
    the one concatenation per call are linear in the bytes fed by construction."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.opcodes = 0
        self.c_bytes = 0
        for name in ("_cobs_decode", "_crc"):
            monkeypatch.setattr(framing, name, self._counting(getattr(framing, name)))

    def _counting(self, fn: Callable[..., object]) -> Callable[..., object]:
        def counted(data: bytes, *args: object) -> object:
            self.c_bytes += len(data)
            return fn(data, *args)

        return counted

    def _global(self, frame: object, event: str, arg: object) -> object:
        if frame.f_code.co_filename.startswith(PROTO):  # type: ignore[attr-defined]
            frame.f_trace_opcodes = True  # type: ignore[attr-defined]
            return self._local
        return None

    def _local(self, frame: object, event: str, arg: object) -> object:
        if event == "opcode":
            self.opcodes += 1
        return self._local

    def run(self, chunks: list[bytes]) -> Decoder:
        self.opcodes = self.c_bytes = 0
        d = Decoder()
        sys.settrace(self._global)  # type: ignore[arg-type]
        try:
            for c in chunks:
                d.feed(c)
        finally:
            sys.settrace(None)
        return d

    @property
    def work(self) -> int:
        return self.opcodes + self.c_bytes


def _max_piece() -> bytes:
    # The most work one piece can cost: every check passes, the message is judged (Invalid).
    raw = bytes([0x40, 1, 2, 40, 0x99, *range(1, 40)])
    return bytes(cobs.encode(raw + binascii.crc_hqx(raw, 0xFFFF).to_bytes(2, "big"))) + b"\0"


def _chunks(data: bytes, rng: random.Random) -> Iterator[bytes]:
    i = 0
    while i < len(data):
        n = rng.randint(1, 96)
        yield data[i : i + n]
        i += n


ADVERSARIAL: dict[str, Callable[[int], list[bytes]]] = {
    # one endless run fed a byte at a time: what makes rescanning framers quadratic
    "no delimiter, 1-byte feeds": lambda n: [b"\x01"] * n,
    "no delimiter, one feed": lambda n: [b"\x01" * n],
    "maximal valid pieces": lambda n: list(_chunks((_max_piece() * n)[:n], random.Random(1))),
    "runs of 47 and 48 bytes": lambda n: list(
        _chunks(((b"\x02" * 47 + b"\0" + b"\x03" * 48 + b"\0") * n)[:n], random.Random(2))
    ),
    "delimiter every other byte": lambda n: list(_chunks(b"\0\x01" * (n // 2), random.Random(3))),
    "random bytes": lambda n: list(_chunks(random.Random(4).randbytes(n), random.Random(5))),
}


@pytest.mark.parametrize("pattern", ADVERSARIAL)
def test_64_kib_of_adversarial_input_costs_linear_work(
    pattern: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    meter = WorkMeter(monkeypatch)
    meter.run(ADVERSARIAL[pattern](32 * 1024))
    half = meter.work
    d = meter.run(ADVERSARIAL[pattern](64 * 1024))
    assert d.buffered <= MAX_WIRE_RUN
    assert meter.work <= 2.1 * half  # doubling the input doubles the work
    assert meter.work <= 60 * 64 * 1024  # and a byte never costs more than a bounded amount


def test_a_huge_feed_does_not_hold_every_piece_at_once() -> None:
    import tracemalloc

    from hexotica.proto import MoveLeg

    frame = Frame(3, 7, MoveLeg(1, 2, 30))
    data = b"\0" * (1 << 20) + encode(frame) + b"\0" * (1 << 20)
    decoder = Decoder()
    tracemalloc.start()
    try:
        frames = decoder.feed(data)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert frames == [frame]
    assert peak < len(data) // 2  # bytes.split of it all peaked near 8x


def test_a_huge_feed_gives_what_the_same_bytes_in_small_reads_give() -> None:
    from hexotica.proto import MoveLeg

    rng = random.Random(5)
    wires = [encode(Frame(rng.randrange(1, 256), i % 256, MoveLeg(1, 2, i % 256)))
             for i in range(20_000)]
    wires.insert(777, b"\x05" * 2000)  # an overlong run straddling a chunk boundary
    data = b"".join(wires) + encode(Frame(0, 1, Quit(), broadcast=True))
    whole, cut = Decoder(), Decoder()
    got = whole.feed(data)
    expected = [f for i in range(0, len(data), 97) for f in cut.feed(data[i : i + 97])]
    assert got == expected
    assert whole.stats == cut.stats
    assert len(got) == 20_001


def test_the_same_bytes_to_several_decoders_decode_alike_and_count_apart() -> None:
    # a bus hands one bytes object to every listener: decoded once, counted by each
    wire = encode(Frame(addr=3, seq=9, message=Quit()))
    decoders = [Decoder() for _ in range(3)]
    results = [d.feed(wire) for d in decoders]
    fresh = Decoder().feed(bytes(bytearray(wire)))  # equal bytes, another object
    assert results == [fresh] * 3
    assert all(d.stats.frames == 1 and d.stats.total_dropped == 0 for d in decoders)
    corrupt = bytearray(wire)
    corrupt[3] ^= 0x40
    bad = bytes(corrupt)
    assert [d.feed(bad) for d in decoders] == [[], [], []]
    assert all(d.stats.dropped[DropReason.CRC] == 1 for d in decoders)


@given(st.integers(min_value=1, max_value=12))
def test_a_decoder_holding_a_partial_frame_reads_the_last_whole_frame_as_its_continuation(
    cut: int,
) -> None:
    wire = encode(Frame(addr=3, seq=9, message=Quit()))
    cut = min(cut, len(wire) - 2)
    Decoder().feed(wire)  # another listener decoded these very bytes as one whole frame
    held, reference = Decoder(), Decoder()
    held.feed(wire[:cut])
    reference.feed(wire[:cut])
    got, expected = held.feed(wire), reference.feed(bytes(bytearray(wire)))
    assert got == expected
    assert held.stats == reference.stats
    assert held.buffered == reference.buffered
