import pytest

from hexotica.proto import (
    ALL_LEGS,
    MAX_SPEED,
    Ack,
    Dirn,
    ErrorRecord,
    Instruction,
    LocalProtocolError,
    Message,
    MoveLeg,
    Nak,
    NakReason,
    Quit,
    ReqStatus,
    SndStatus,
    StartLeg,
    StopLeg,
)
from hexotica.proto.replies import ACKED, ACKS, REPLY_TYPE, acknowledges, answers

REQUESTS: list[Message] = [MoveLeg(0, 1, 100), StartLeg(1, 50), StopLeg(ALL_LEGS),
                           ReqStatus(1), Dirn(0, 0.5), Quit()]


def _status(leg: int) -> SndStatus:
    return SndStatus(leg, 0, True, False, ErrorRecord.NONE)


def test_every_request_has_one_kind_of_positive_answer() -> None:
    assert set(ACKED) == {Instruction.MOVE_LEG, Instruction.START_LEG, Instruction.STOP_LEG,
                          Instruction.DIRN, Instruction.QUIT}
    assert REPLY_TYPE[Instruction.REQ_STATUS] is SndStatus
    assert {r.instruction for r in REQUESTS} == set(REPLY_TYPE)
    assert all(ACKS[i] == Ack(i) for i in ACKED)


@pytest.mark.parametrize("request_", REQUESTS, ids=lambda m: type(m).__name__)
def test_what_answers_a_request_and_what_does_not(request_: Message) -> None:
    instr = Instruction(request_.instruction)
    positive: Message = _status(1) if isinstance(request_, ReqStatus) else Ack(instr)
    assert acknowledges(request_, positive)
    assert answers(request_, positive)
    nak = Nak(instr, NakReason.NO_SUCH_LEG)
    assert answers(request_, nak)
    assert not acknowledges(request_, nak)
    others: list[Message] = [Nak(Instruction.QUIT if instr != Instruction.QUIT
                                 else Instruction.DIRN, NakReason.BAD_VALUE), _status(0)]
    others += [Ack(i) for i in ACKED if i != instr]
    for other in others:
        assert not answers(request_, other), other


def test_a_status_answers_only_the_leg_asked_about() -> None:
    assert answers(ReqStatus(1), _status(1))
    assert not answers(ReqStatus(1), _status(0))


def test_the_foot_speed_limit_is_the_move_leg_schema_s() -> None:
    assert MAX_SPEED == 255
    MoveLeg(0, 0, MAX_SPEED)
    with pytest.raises(LocalProtocolError):
        MoveLeg(0, 0, MAX_SPEED + 1)
