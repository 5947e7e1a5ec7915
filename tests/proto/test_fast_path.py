"""The generated decoders, interning, drafts and feed's one-frame path, against construct."""

from __future__ import annotations

import binascii
import dataclasses
import itertools
from collections.abc import Iterator
from typing import Any

import pytest
from cobs import cobs
from hypothesis import given
from hypothesis import strategies as st

from hexotica.proto import (
    ALL_LEGS,
    Ack,
    Decoder,
    Dirn,
    DropReason,
    ErrorRecord,
    Frame,
    Instruction,
    Invalid,
    MoveLeg,
    Nak,
    NakReason,
    Quit,
    ReqStatus,
    Severity,
    SndStatus,
    StartLeg,
    StopLeg,
    decode,
    decode_piece,
    decoders,
    encode,
    framing,
)
from hexotica.proto import reference as ref
from hexotica.proto import schema as sc
from hexotica.proto.messages import WireStruct, _bind, draft, shape
from tests.proto.strategies import crc_valid_pieces, frames, garbage

#: one ctl byte per kind of frame the table distinguishes
KINDS = {"request": 0x40, "broadcast": 0x50, "reply": 0x60, "nak": 0x68}


def piece(ctl: int, addr: int, payload: bytes, seq: int = 9) -> bytes:
    raw = bytes([ctl, addr, seq, len(payload)]) + payload
    out: bytes = cobs.encode(raw + binascii.crc_hqx(raw, 0xFFFF).to_bytes(2, "big"))
    return out


def agree(p: bytes) -> Any:
    """decode_piece and the construct reference give equal results of the same shape."""
    got, want = decode_piece(p), ref.decode_piece(p)
    assert got == want, p.hex()
    if isinstance(want, Frame):
        assert isinstance(got, Frame)
        assert shape(got.message) == shape(want.message), p.hex()
    return got


def _payloads(kind: str, instruction: int) -> Iterator[bytes]:
    # Both ends of every range, one past each checked field, and one byte too few and too many.
    reply, nak = kind in ("reply", "nak"), kind == "nak"
    cls = decoders.recognise(reply, nak, instruction)
    layout = (cls or Quit).LAYOUT
    for values in decoders._samples(layout, instruction):
        body = layout.struct.pack(*values)
        yield body
        yield body + b"\x01"
        if len(body) > 1:
            yield body[:-1]


@pytest.mark.parametrize("kind", KINDS)
def test_every_table_entry_agrees_with_construct(kind: str) -> None:
    for instruction in range(256):
        for payload in _payloads(kind, instruction):
            for addr in (0, 1, 255):
                agree(piece(KINDS[kind], addr, payload))


@given(
    st.sampled_from(sorted(KINDS)),
    st.integers(1, 7) | st.integers(0, 255),
    st.lists(
        st.sampled_from([0, 1, 2, 3, 4, 0x7A, 0x85, 0xFE, 0xFF]) | st.integers(0, 255), max_size=12
    ),
    st.sampled_from([0, 1, 255]) | st.integers(0, 255),
)
def test_generated_decoders_agree_with_construct_on_any_payload(
    kind: str, instruction: int, args: list[int], addr: int
) -> None:
    agree(piece(KINDS[kind], addr, bytes([instruction, *args])))


def test_every_table_entry_is_a_generated_decoder_with_its_source_or_a_drop() -> None:
    table = framing.GENERATED
    for ctl, row in enumerate(table.judge):
        meaning = framing._CTL_MEANING[ctl]
        for judge in row:
            if isinstance(meaning, DropReason):
                assert judge(b"") is meaning
            else:
                assert judge in table.judges
                assert judge.__name__ in table.sources
    names = {j.__name__ for j in table.judges}
    assert {"request_MoveLeg", "broadcast_Dirn", "reply_SndStatus", "nak_Nak"} <= names


# --- interning ------------------------------------------------------------------------------

INTERNED = {ReqStatus, StopLeg, Quit, Ack, Nak}


def test_exactly_the_classes_with_few_payloads_are_interned() -> None:
    assert set(framing.GENERATED.interned) == INTERNED
    for cls in (MoveLeg, StartLeg, Dirn, SndStatus):
        space = 1
        for f in cls.LAYOUT.fields:
            space *= len(f.valids)
        assert space > decoders.INTERN_LIMIT, cls


interned_frames = st.one_of(
    st.builds(
        lambda a, s, leg: Frame(a, s, ReqStatus(leg)),
        st.integers(1, 255),
        st.integers(0, 255),
        st.integers(0, 254),
    ),
    st.builds(
        lambda a, s, leg: Frame(a, s, StopLeg(leg)),
        st.integers(1, 255),
        st.integers(0, 255),
        st.integers(0, 255),
    ),
    st.builds(lambda s: Frame(0, s, StopLeg(ALL_LEGS), broadcast=True), st.integers(0, 255)),
    st.builds(
        lambda a, i: Frame(a, 0, Ack(i), reply=True),
        st.integers(1, 255),
        st.sampled_from([1, 2, 3, 6, 7]),
    ),
    st.builds(
        lambda a, i, r: Frame(a, 0, Nak(i, r), reply=True),
        st.integers(1, 255),
        st.integers(0, 255),
        st.sampled_from(NakReason),
    ),
    st.builds(lambda a: Frame(a, 1, Quit()), st.integers(1, 255)),
)


@given(st.lists(interned_frames, min_size=2, max_size=30))
def test_interning_never_returns_an_object_for_other_fields(sent: list[Frame]) -> None:
    got = [decode(encode(f)) for f in sent]
    assert got == sent
    for f, g in zip(sent, got, strict=True):
        assert shape(g.message) == shape(f.message)
    for a, b in itertools.pairwise(got):
        same_bytes = a.message._wire == b.message._wire  # type: ignore[union-attr]
        assert (a.message is b.message) == (same_bytes and type(a.message) is type(b.message))


def test_each_interned_message_is_what_its_payload_decodes_to_and_the_cache_is_bounded() -> None:
    for leg in range(256):  # every payload, valid or not, of two interned classes
        for p in (bytes([4, leg]), bytes([3, leg])):
            agree(piece(0x40, 1, p))
    for instruction in range(256):
        for reason in range(6):
            agree(piece(0x68, 1, bytes([instruction, reason])))
    for cls, cache in framing.GENERATED.interned.items():
        space = 1
        for f in cls.LAYOUT.fields:
            space *= len(f.valids)
        assert len(cache) <= space
        ctl = 0x68 if cls is Nak else 0x60 if cls is Ack else 0x40
        for payload, message in cache.items():
            assert isinstance(message, WireStruct)
            assert type(message) is cls
            assert message._wire == cls.LAYOUT.struct.unpack(payload)
            frame = ref.decode_piece(piece(ctl, 1, payload))
            assert isinstance(frame, Frame)
            assert frame.message == message
            assert shape(frame.message) == shape(message)


def test_a_refused_payload_is_never_interned() -> None:
    cache = framing.GENERATED.interned[ReqStatus]
    frame = decode_piece(piece(0x40, 1, bytes([4, 0xFF])))  # leg 0xFF: not for REQ_STATUS
    assert isinstance(frame, Frame)
    assert frame.message == Invalid(4, NakReason.BAD_VALUE)
    assert bytes([4, 0xFF]) not in cache


# --- immutability and identity of what the decoder builds --------------------------------------

ONE_OF_EACH = [
    Frame(3, 7, MoveLeg(1, 2, 100)),
    Frame(3, 7, StartLeg(ALL_LEGS, 9)),
    Frame(3, 7, StopLeg(2)),
    Frame(3, 7, ReqStatus(5)),
    Frame(0, 7, Dirn(ALL_LEGS, -1.25), broadcast=True),
    Frame(0, 7, Quit(), broadcast=True),
    Frame(
        3,
        7,
        SndStatus(1, 3, True, False, ErrorRecord(10, 1, 2, Severity.WARNING, True)),
        reply=True,
    ),
    Frame(3, 7, Ack(Instruction.DIRN), reply=True),
    Frame(3, 7, Nak(0x42, NakReason.FATAL_LATCHED), reply=True),
]


def _objects(frame: Frame) -> list[Any]:
    out: list[Any] = [frame, frame.message]
    if isinstance(frame.message, SndStatus):
        out.append(frame.message.error)
    return out


def _refusal(obj: Any) -> type[BaseException] | None:
    try:
        obj.extra = 1
    except Exception as exc:  # CPython 3.11's slotted frozen dataclasses raise TypeError here
        return type(exc)
    return None


@pytest.mark.parametrize("sent", ONE_OF_EACH, ids=lambda f: type(f.message).__name__)
def test_decoded_objects_are_frozen_and_indistinguishable_from_constructed_ones(
    sent: Frame,
) -> None:
    got = decode(encode(sent))
    for made, built in zip(_objects(got), _objects(sent), strict=True):
        assert type(made) is type(built)  # the public class, not a draft
        assert made == built
        assert hash(made) == hash(built)
        assert shape(made) == shape(built) if isinstance(made, WireStruct) else True
        assert not hasattr(made, "__dict__")
        for f in dataclasses.fields(made):
            with pytest.raises(dataclasses.FrozenInstanceError):
                setattr(made, f.name, getattr(made, f.name))
            with pytest.raises(dataclasses.FrozenInstanceError):
                delattr(made, f.name)
        assert _refusal(made) is _refusal(built)  # a new attribute: whatever init's refusal is
    assert dataclasses.replace(got, seq=8) == dataclasses.replace(sent, seq=8)


def test_a_draft_needs_a_class_with_its_own_slots() -> None:
    class Plain:
        pass

    with pytest.raises(TypeError, match="no __slots__ of its own"):
        draft(Plain)


def test_a_field_without_a_default_mapping_must_define_args() -> None:
    import construct as cs

    @dataclasses.dataclass(frozen=True, slots=True)
    class Tilt(WireStruct):
        tilt: float
        _wire: tuple[int, ...] = dataclasses.field(init=False, repr=False, compare=False)

    with pytest.raises(TypeError, match=r"Tilt.tilt \(float\) has no default mapping"):
        _bind(cs.Struct("tilt" / cs.Int8ub))(Tilt)


def test_self_check_catches_a_table_entry_that_decodes_another_message() -> None:
    table = decoders.table(Frame, sc.HEADER_LAYOUT, framing._OVERHEAD, framing._CTL_MEANING)
    judge = [row[:] for row in table.judge]
    judge[0x40][1] = judge[0x40][2]  # MOVE_LEG read as START_LEG
    with pytest.raises(AssertionError, match="ctl 0x40 instruction 0x01"):
        decoders.self_check(Frame, sc.HEADER_LAYOUT, framing._OVERHEAD, framing._CTL_MEANING, judge)


def test_self_check_catches_a_decoder_that_stores_the_wrong_type() -> None:
    table = decoders.table(Frame, sc.HEADER_LAYOUT, framing._OVERHEAD, framing._CTL_MEANING)
    judge = [row[:] for row in table.judge]
    real = judge[0x60][5]

    def int_flags(raw: bytes) -> Any:  # in_pos as 1, not True: equal, but not what init makes
        frame = real(raw)
        if isinstance(frame, Frame) and isinstance(frame.message, SndStatus):
            object.__setattr__(frame.message, "in_pos", int(frame.message.in_pos))
        return frame

    judge[0x60][5] = int_flags
    with pytest.raises(AssertionError, match="ctl 0x60 instruction 0x05"):
        decoders.self_check(Frame, sc.HEADER_LAYOUT, framing._OVERHEAD, framing._CTL_MEANING, judge)


# --- Decoder.feed's one-frame path ----------------------------------------------------------

delimited = st.one_of(
    frames.map(encode),
    crc_valid_pieces().map(lambda p: b"\0" + p + b"\0"),
    garbage.map(lambda g: b"\0" + g.replace(b"\0", b"") + b"\0"),
    st.just(b"\0\0"),
)


@given(st.lists(delimited, max_size=12))
def test_one_frame_per_feed_gives_what_the_general_loop_gives(wires: list[bytes]) -> None:
    one_by_one = Decoder()
    got = [f for w in wires for f in one_by_one.feed(w)]
    whole = Decoder()
    assert got == whole.feed(b"".join(wires))
    assert one_by_one.stats == whole.stats
    assert one_by_one.buffered == whole.buffered == 0


def test_one_frame_after_a_partial_one_is_not_mistaken_for_a_whole_feed() -> None:
    a, b = Frame(1, 0, ReqStatus(1)), Frame(2, 0, MoveLeg(1, 2, 3))
    wa, wb = encode(a), encode(b)
    d = Decoder()
    assert d.feed(wa[:-3]) == []
    assert d.feed(wa[-3:] + wb[1:]) == [a, b]  # ends the partial frame, then a whole one
    assert d.stats.frames == 2
    assert d.feed(b"\x01" * 60) == []  # an overflowed run in progress, ended by b's first 0x00
    assert d.feed(wb) == [b]
    assert d.stats.frames == 3
    assert d.stats.dropped[DropReason.OVERFLOW] == 1
