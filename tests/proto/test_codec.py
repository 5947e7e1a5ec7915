"""Round trips, canonical encoding, and the fast codec against the construct reference."""

from hypothesis import given
from hypothesis import strategies as st

from hexotica.proto import DropReason, Frame, Invalid, NakReason, decode, decode_piece, encode
from hexotica.proto import reference as ref
from tests.proto.strategies import crc_valid_pieces, frames, garbage, wires


@given(frames)
def test_every_frame_round_trips(frame: Frame) -> None:
    assert decode(encode(frame)) == frame


@given(frames)
def test_fast_encoding_is_the_construct_encoding(frame: Frame) -> None:
    assert encode(frame) == ref.encode(frame)


@given(wires)
def test_encoding_is_canonical(wire: bytes) -> None:
    assert encode(decode(wire)) == wire


@given(crc_valid_pieces())
def test_anything_that_decodes_to_a_message_re_encodes_to_the_same_bytes(piece: bytes) -> None:
    result = decode_piece(piece)
    if isinstance(result, Frame) and not isinstance(result.message, Invalid):
        assert encode(result) == b"\0" + piece + b"\0"


@given(crc_valid_pieces())
def test_fast_decoder_agrees_with_construct_on_crc_valid_pieces(piece: bytes) -> None:
    assert decode_piece(piece) == ref.decode_piece(piece)


@given(garbage.filter(lambda b: 0 not in b))
def test_fast_decoder_agrees_with_construct_on_arbitrary_pieces(piece: bytes) -> None:
    assert decode_piece(piece) == ref.decode_piece(piece)


@given(wires, st.data())
def test_fast_decoder_agrees_with_construct_on_mutated_frames(
    wire: bytes, data: st.DataObject
) -> None:
    piece = bytearray(wire[1:-1])
    for _ in range(data.draw(st.integers(1, 3))):
        i = data.draw(st.integers(0, len(piece) - 1))
        op = data.draw(st.sampled_from(["flip", "set", "drop", "insert"]))
        if op == "flip":
            piece[i] ^= 1 << data.draw(st.integers(0, 7))
        elif op == "set":
            piece[i] = data.draw(st.integers(1, 255))
        elif op == "drop" and len(piece) > 1:
            del piece[i]
        else:
            piece.insert(i, data.draw(st.integers(1, 255)))
    piece = piece.replace(b"\0", b"\1")
    assert decode_piece(bytes(piece)) == ref.decode_piece(bytes(piece))


def test_every_drop_reason_and_invalid_reason_is_reachable_by_the_differential_inputs() -> None:
    # guards the strategies above: if they stopped reaching a layer, the agreement would be moot
    import binascii

    from cobs import cobs

    def piece(ctl: int, addr: int, payload: bytes, length: int | None = None) -> bytes:
        raw = bytes([ctl, addr, 0, len(payload) if length is None else length]) + payload
        out: bytes = cobs.encode(raw + binascii.crc_hqx(raw, 0xFFFF).to_bytes(2, "big"))
        return out

    cases = {
        DropReason.COBS: b"\x05\x01",
        DropReason.LENGTH: piece(0x40, 1, b"\x07", length=2),
        DropReason.CRC: cobs.encode(b"\x40\x01\x00\x01\x07\x00\x00"),
        DropReason.VERSION: piece(0x80, 1, b"\x07"),
        DropReason.RESERVED: piece(0x41, 1, b"\x07"),
        DropReason.FLAGS: piece(0x70, 1, b"\x07"),
        DropReason.ADDRESS: piece(0x40, 0, b"\x07"),
        DropReason.OVERFLOW: b"\x01" * 48,
    }
    for reason, p in cases.items():
        assert decode_piece(p) == reason == ref.decode_piece(p)
    invalid = {
        piece(0x40, 1, b"\x09"): Invalid(9, NakReason(1)),
        piece(0x40, 1, b"\x05" + bytes(9)): Invalid(5, NakReason(1)),  # SND_STATUS is not a request
        piece(0x40, 1, b"\x01\x00\x04\x00"): Invalid(1, NakReason(3)),  # via 4
        piece(0x40, 1, b"\x01\x00\x00"): Invalid(1, NakReason(3)),  # short
        piece(0x40, 1, b"\x02\x00\x00\x01"): Invalid(2, NakReason(3)),  # reserved byte
        piece(0x50, 0, b"\x03\x01"): Invalid(3, NakReason(3)),  # broadcast STOP_LEG of one leg
        # REQ_STATUS is answered by SND_STATUS, not ACK
        piece(0x60, 1, b"\x04"): Invalid(4, NakReason(3)),
        piece(0x68, 1, b"\x01\x05"): Invalid(1, NakReason(3)),  # NAK reason 5
    }
    for p, expected in invalid.items():
        got = decode_piece(p)
        assert isinstance(got, Frame)
        assert got.message == expected
        assert ref.decode_piece(p) == got
