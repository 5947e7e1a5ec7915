import math
from dataclasses import fields

import pytest
from hypothesis import given

from hexotica.errors import HexoticaError
from hexotica.proto import (
    ALL_LEGS,
    Ack,
    Dirn,
    ErrorRecord,
    Frame,
    Instruction,
    Invalid,
    LocalProtocolError,
    Message,
    MoveLeg,
    Nak,
    NakReason,
    ProtocolError,
    Quit,
    RemoteProtocolError,
    ReqStatus,
    Severity,
    SndStatus,
    StartLeg,
    StopLeg,
    decode,
    encode,
)
from tests.proto.strategies import frames, replies, requests


@pytest.mark.parametrize(
    ("build", "says"),
    [
        (lambda: MoveLeg(255, 0, 0), "MoveLeg.leg must be in 0..254, got 255"),
        (lambda: MoveLeg(0, 4, 0), "MoveLeg.via must be in 0..3, got 4"),
        (lambda: MoveLeg(0, 0, 256), "MoveLeg.speed must be in 0..255, got 256"),
        (lambda: MoveLeg(0, 0, -1), "MoveLeg.speed must be in 0..255, got -1"),
        (lambda: MoveLeg(1.0, 0, 0), "MoveLeg.leg must be in 0..254, got 1.0"),  # type: ignore[arg-type]
        (lambda: ReqStatus(ALL_LEGS), "ReqStatus.leg must be in 0..254, got 255"),
        (lambda: StartLeg(0, 300), "StartLeg.speed must be in 0..255, got 300"),
        (lambda: StopLeg(256), "StopLeg.leg must be in 0..255, got 256"),
        (lambda: SndStatus(0, 0, 2, False, ErrorRecord.NONE), "SndStatus.in_pos must be in 0..1"),  # type: ignore[arg-type]
        (lambda: SndStatus(0, 0, True, False, None), "SndStatus.error must be an ErrorRecord"),  # type: ignore[arg-type]
        (lambda: ErrorRecord(0, 0, 0, 4, False), "ErrorRecord.severity must be in 0..3, got 4"),  # type: ignore[arg-type]
        (lambda: Ack(Instruction.REQ_STATUS), "Ack.instruction must be one of 1, 2, 3, 6, 7, got"),
        (lambda: Nak(1, 0), "Nak.reason must be in 1..4, got 0"),  # type: ignore[arg-type]
        (lambda: Dirn(0, 3.2), "Dirn.alpha must be a finite angle in -3.1416..3.1416 rad"),
        (lambda: Dirn(0, math.nan), "Dirn.alpha must be a finite angle"),
        (lambda: Dirn(0, math.inf), "Dirn.alpha must be a finite angle"),
        (lambda: Dirn(0, "1"), "Dirn.alpha must be a finite angle"),  # type: ignore[arg-type]
    ],
)
def test_out_of_range_field_raises_naming_field_and_range(build: object, says: str) -> None:
    with pytest.raises(LocalProtocolError) as exc:
        build()  # type: ignore[operator]
    assert says in str(exc.value)


def test_errors_form_one_hierarchy() -> None:
    assert issubclass(LocalProtocolError, ProtocolError)
    assert issubclass(RemoteProtocolError, ProtocolError)
    assert issubclass(ProtocolError, HexoticaError)


@pytest.mark.parametrize(
    ("alpha", "units"),
    [
        (0.00004, 0),
        (0.00006, 1),
        (-0.00006, -1),
        (0.00005, 0),  # 0.5 unit: ties to even
        (0.00015, 1),  # 1.5 units in decimal, but 0.00015 * 10000 is 1.4999999999999998
        (math.pi, 31416),
        (-math.pi, -31416),
        (3.14165, 31416),  # 31416.5 rounds to the even 31416, still in range
    ],
)
def test_alpha_rounds_to_nearest_1e4_rad_ties_to_even(alpha: float, units: int) -> None:
    assert Dirn(0, alpha).alpha_units == units
    assert Dirn(0, alpha).alpha == units / 10_000


def test_every_alpha_wire_value_survives_radians_and_back() -> None:
    for units in range(-31416, 31417):
        d = Dirn(0, units / 10_000)
        assert d.alpha_units == units
        assert Dirn(0, d.alpha) == d


def test_dirn_stores_the_quantized_angle() -> None:
    assert Dirn(1, 0.12344) == Dirn(1, 0.1234)
    assert Dirn(1, 0.12344).alpha == 0.1234


@given(requests | replies)
def test_decoded_messages_have_the_declared_field_types(message: Message) -> None:
    frame = Frame(1, 0, message, reply=type(message) in (Ack, Nak, SndStatus))
    decoded = decode(encode(frame)).message
    assert decoded == message
    for f in fields(decoded):
        if f.init:
            assert type(getattr(decoded, f.name)) is type(getattr(message, f.name)), f.name


def test_flags_and_enums_are_normalized_at_construction() -> None:
    s = SndStatus(0, 0, 1, 0, ErrorRecord(10, 0, 0, 1, 1))  # type: ignore[arg-type]
    assert s.in_pos is True
    assert s.moving is False
    assert s.error.severity is Severity.WARNING
    assert s.error.new is True
    assert Ack(1).instruction is Instruction.MOVE_LEG  # type: ignore[arg-type]
    assert Nak(9, 4).reason is NakReason.FATAL_LATCHED  # type: ignore[arg-type]


def test_error_record_none_is_all_zero() -> None:
    assert ErrorRecord(0, 0, 0, Severity.NONE, False) == ErrorRecord.NONE


@pytest.mark.parametrize(
    ("build", "says"),
    [
        (lambda: Frame(0, 0, MoveLeg(0, 0, 0)), "addr 0 is the master"),
        (lambda: Frame(1, 256, Quit()), "must be in 0..255"),
        (lambda: Frame(1, 0, Quit(), reply=True, broadcast=True), "both a reply and a broadcast"),
        (lambda: Frame(0, 0, MoveLeg(0, 0, 0), broadcast=True), "may be broadcast"),
        (lambda: Frame(0, 0, StopLeg(1), broadcast=True), "may be broadcast"),
        (lambda: Frame(3, 0, Quit(), broadcast=True), "a broadcast goes to addr 0"),
        (lambda: Frame(1, 0, Ack(Instruction.QUIT)), "Ack cannot be sent as a request"),
        (lambda: Frame(1, 0, ReqStatus(0), reply=True), "ReqStatus cannot be sent as a reply"),
        (lambda: Frame(0, 0, Ack(Instruction.QUIT), reply=True), "addr 0 is the master"),
    ],
)
def test_frame_refuses_combinations_the_protocol_forbids(build: object, says: str) -> None:
    with pytest.raises(LocalProtocolError, match=says):
        build()  # type: ignore[operator]


def test_invalid_cannot_be_encoded_but_says_its_nak() -> None:
    invalid = Invalid(0x42, NakReason.UNKNOWN_INSTRUCTION)
    with pytest.raises(LocalProtocolError, match="cannot be encoded"):
        encode(Frame(1, 0, invalid))
    assert invalid.nak() == Nak(0x42, NakReason.UNKNOWN_INSTRUCTION)


@given(frames)
def test_nak_property_is_exactly_a_nak_message(frame: Frame) -> None:
    assert frame.nak == isinstance(frame.message, Nak)


def test_strict_decode_names_the_drop_reason() -> None:
    wire = bytearray(encode(Frame(1, 0, Quit())))
    wire[-2] ^= 1
    with pytest.raises(RemoteProtocolError, match="crc"):
        decode(bytes(wire))
    with pytest.raises(RemoteProtocolError, match="expected one frame"):
        decode(b"\0\0")


def test_request_classes_carry_their_instruction() -> None:
    assert [
        c.instruction for c in (MoveLeg, StartLeg, StopLeg, ReqStatus, SndStatus, Dirn, Quit)
    ] == [*Instruction]


def test_known_instructions_and_error_codes_normalize_the_same_on_both_paths() -> None:
    from hexotica.proto import ErrorCode

    nak = Nak(1, NakReason.BAD_VALUE)
    assert nak.instruction is Instruction.MOVE_LEG
    assert Nak(0x42, NakReason.BAD_VALUE).instruction == 0x42
    record = ErrorRecord(ErrorCode.MTR_SPD_LTD, 0, 0, Severity.WARNING, True)
    assert type(record.num) is int
    status = SndStatus(0, 0, True, True, record)
    decoded = decode(encode(Frame(1, 0, status, reply=True))).message
    assert type(decoded.error.num) is int  # type: ignore[union-attr]
    assert decode(encode(Frame(1, 0, nak, reply=True))).message.instruction is Instruction.MOVE_LEG
