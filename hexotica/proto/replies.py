"""Which reply answers which request: PROTOCOL.md section 2's last rules, written once.

Theory of operation
-------------------
A unicast request gets exactly one kind of positive answer, or a NAK:

- REQ_STATUS is answered by SND_STATUS *for the leg asked about* (it is the acknowledgement);
- every other request (MOVE_LEG, START_LEG, STOP_LEG, DIRN, QUIT) by ACK echoing its
  instruction;
- any request may be refused by a NAK echoing its instruction.

The set of instructions an ACK may echo is the ACK schema's (:data:`hexotica.proto.schema.ACK`),
so :data:`ACKED` is read off the schema rather than listed again. The bus master checks each
reply with :func:`answers`, the slave answers with :data:`ACKS`, the master's leg proxies and
the fuzzer draw on the same table, and :mod:`hexotica.proto.wire` measures the longest reply
from it.
"""

from __future__ import annotations

from typing import Final

from hexotica.proto.constants import Instruction
from hexotica.proto.messages import Ack, Message, Nak, ReqStatus, SndStatus

__all__ = ["ACKED", "ACKS", "REPLY_TYPE", "acknowledges", "answers"]

#: the requests answered by ACK, in instruction order (the ACK schema's valid values)
ACKED: Final[tuple[Instruction, ...]] = tuple(
    sorted(Instruction(i) for i in Ack.LAYOUT.fields[0].valids)
)
#: every request instruction -> the type of its positive answer
REPLY_TYPE: Final[dict[Instruction, type[Message]]] = {
    **dict.fromkeys(ACKED, Ack), Instruction.REQ_STATUS: SndStatus,
}
#: the ACK of each acknowledged request: a message is immutable, so one of each serves
ACKS: Final[dict[Instruction, Ack]] = {i: Ack(i) for i in ACKED}


def acknowledges(request: Message, reply: Message) -> bool:
    """Whether ``reply`` is ``request``'s positive answer: SND_STATUS for the same leg to a
    REQ_STATUS, ACK of the same instruction to any other request. A NAK is not."""
    if isinstance(request, ReqStatus):
        return isinstance(reply, SndStatus) and reply.leg == request.leg
    return isinstance(reply, Ack) and int(reply.instruction) == int(request.instruction) \
        and request.instruction in REPLY_TYPE


def answers(request: Message, reply: Message) -> bool:
    """Whether ``reply`` answers ``request`` at all: its positive answer
    (:func:`acknowledges`) or a NAK of the same instruction."""
    if isinstance(reply, Nak):
        return int(reply.instruction) == int(request.instruction)
    return acknowledges(request, reply)
