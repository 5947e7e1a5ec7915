"""Integer fields take integers: not floats, not bools, not None; a frame's message is a message."""

from typing import Any

import pytest

from hexotica.proto import (
    Ack,
    Dirn,
    ErrorRecord,
    Frame,
    Instruction,
    LocalProtocolError,
    Message,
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
    encode,
)


@pytest.mark.parametrize(
    ("kwargs", "said"),
    [
        ({"addr": 1.0}, "Frame.addr must be an integer 0..255, got float 1.0"),
        ({"addr": True}, "Frame.addr must be an integer 0..255, got bool True"),
        ({"seq": 2.0}, "Frame.seq must be an integer 0..255, got float 2.0"),
        ({"seq": False}, "Frame.seq must be an integer 0..255, got bool False"),
        ({"seq": "3"}, "Frame.seq must be an integer 0..255, got str '3'"),
        ({"seq": 256}, "Frame.seq must be in 0..255, got 256"),
        ({"message": None}, "Frame.message must be a message"),
        ({"message": "x"}, "Frame.message must be a message .* got str 'x'"),
        ({"message": ReqStatus}, "Frame.message must be a message"),
    ],
)
def test_frame_refuses_what_is_not_its_type_at_construction(
    kwargs: dict[str, Any], said: str
) -> None:
    args: dict[str, Any] = {"addr": 1, "seq": 0, "message": ReqStatus(0)} | kwargs
    with pytest.raises(LocalProtocolError, match=said):
        Frame(**args)


@pytest.mark.parametrize(
    ("build", "said"),
    [
        (lambda: MoveLeg(True, 0, 0), "MoveLeg.leg must be an integer, not a bool, got True"),
        (lambda: MoveLeg(0, False, 0), "MoveLeg.via must be an integer, not a bool"),
        (lambda: MoveLeg(0, 0, 1.0), "MoveLeg.speed must be in 0..255, got 1.0"),  # type: ignore[arg-type]
        (lambda: StartLeg(0, True), "StartLeg.speed must be an integer, not a bool"),
        (lambda: StopLeg(True), "StopLeg.leg must be an integer, not a bool"),
        (lambda: ReqStatus(False), "ReqStatus.leg must be an integer, not a bool"),
        (lambda: ReqStatus(None), "ReqStatus.leg must be in"),  # type: ignore[arg-type]
        (lambda: Dirn(True, 0.5), "Dirn.leg must be an integer, not a bool"),
        (lambda: Dirn(1, True), "Dirn.alpha must be a number, not a bool"),
        (lambda: Ack(True), "Ack.instruction must be an integer, not a bool"),  # type: ignore[arg-type]
        (lambda: Nak(True, NakReason.BAD_VALUE), "Nak.instruction must be an integer, not a bool"),
        (lambda: Nak(1, True), "Nak.reason must be an integer, not a bool"),  # type: ignore[arg-type]
        (
            lambda: ErrorRecord(True, 0, 0, Severity.NONE, False),
            "ErrorRecord.num must be an integer, not a bool",
        ),
        (
            lambda: ErrorRecord(0, 0, 0, True, False),  # type: ignore[arg-type]
            "ErrorRecord.severity must be an integer, not a bool",
        ),
        (
            lambda: SndStatus(True, 0, False, False, ErrorRecord.NONE),
            "SndStatus.leg must be an integer, not a bool",
        ),
    ],
)
def test_message_integer_fields_refuse_bools_and_floats(build: Any, said: str) -> None:
    with pytest.raises(LocalProtocolError, match=said):
        build()


def test_flags_still_take_bools_and_enums_still_count_as_integers() -> None:
    error = ErrorRecord(3, 1, 2, Severity.WARNING, True)
    status = SndStatus(1, 2, True, False, error)
    cases: list[tuple[Message, bool]] = [
        (status, True),
        (Ack(Instruction.DIRN), True),
        (Nak(Instruction.MOVE_LEG, NakReason.BAD_VALUE), True),
        (Quit(), False),
        (Dirn(2, 0.25), False),
    ]
    for message, reply in cases:
        frame = Frame(7, 9, message, reply=reply)
        assert decode(encode(frame)) == frame
