import binascii

import pytest
from cobs import cobs
from hypothesis import given
from hypothesis import strategies as st

from hexotica.proto import reference as ref


def test_crc_check_values_of_protocol_section_6() -> None:
    assert binascii.crc_hqx(b"123456789", 0xFFFF) == 0x29B1
    assert ref.crc16_bitwise(b"123456789") == 0x29B1
    # CRC-16/XMODEM (init 0): what a decoder that gets the init wrong would compute
    assert ref.crc16_bitwise(b"123456789", 0) == 0x31C3


@given(st.binary(max_size=300))
def test_bitwise_crc_agrees_with_crc_hqx(data: bytes) -> None:
    assert ref.crc16_bitwise(data) == binascii.crc_hqx(data, 0xFFFF)


@given(st.binary(max_size=100))
def test_crc_over_data_and_its_big_endian_crc_is_zero(data: bytes) -> None:
    # the decoder's one-call CRC check relies on this
    crc = binascii.crc_hqx(data, 0xFFFF)
    assert binascii.crc_hqx(data + crc.to_bytes(2, "big"), 0xFFFF) == 0


COBS_VECTORS = [
    ("00", "01 01"),
    ("11 22 00 33", "03 11 22 02 33"),
    ("11 00 00 00", "02 11 01 01 01"),
    (bytes(range(1, 255)).hex(), "ff " + bytes(range(1, 255)).hex()),
]


@pytest.mark.parametrize(("plain", "stuffed"), COBS_VECTORS)
def test_cobs_vectors_of_protocol_section_6(plain: str, stuffed: str) -> None:
    p, s = bytes.fromhex(plain), bytes.fromhex(stuffed)
    assert ref.cobs_encode(p) == s
    assert ref.cobs_decode(s) == p
    assert cobs.encode(p) == s
    assert cobs.decode(s) == p


bytes_with_runs = st.lists(
    st.sampled_from([b"\0", b"\1", b"\xff"]) | st.binary(max_size=300), max_size=6
).map(b"".join)


@given(bytes_with_runs)
def test_reference_cobs_agrees_with_the_c_extension(data: bytes) -> None:
    stuffed = ref.cobs_encode(data)
    assert stuffed == cobs.encode(data)
    assert 0 not in stuffed
    assert ref.cobs_decode(stuffed) == data


@given(st.binary(max_size=60))
def test_reference_cobs_refuses_what_the_c_extension_refuses(data: bytes) -> None:
    try:
        c_result: bytes | None = cobs.decode(data)
    except cobs.DecodeError:
        c_result = None
    try:
        ref_result: bytes | None = ref.cobs_decode(data)
    except ValueError:
        ref_result = None
    assert c_result == ref_result
