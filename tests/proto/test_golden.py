"""Golden vectors, derived by hand from PROTOCOL.md (ctl = 0x40 version 1, +0x20 RSP,
+0x10 BCAST, +0x08 NAK; big-endian fields; CRC-16/CCITT-FALSE; COBS per the paper).

The CRC bytes were computed with the bitwise shift register and are checked against it here.
"""

import pytest

from hexotica.proto import (
    ALL_LEGS,
    Ack,
    Decoder,
    Dirn,
    ErrorCode,
    ErrorRecord,
    Frame,
    Instruction,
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
from hexotica.proto import reference as ref

GOLDEN = [
    # no zero in raw: one COBS block, code = 1 + 10 bytes
    (
        Frame(3, 7, MoveLeg(1, 2, 100)),
        "40 03 07 04 01 01 02 64 55 ef",
        "00 0b 40 03 07 04 01 01 02 64 55 ef 00",
    ),
    # seq 0, leg 0 and the reserved byte are zeros: four COBS blocks
    (
        Frame(1, 0, StartLeg(0, 50)),
        "40 01 00 04 02 00 32 00 78 16",
        "00 03 40 01 03 04 02 02 32 03 78 16 00",
    ),
    (Frame(2, 1, StopLeg(ALL_LEGS)), "40 02 01 02 03 ff 73 f4", "00 09 40 02 01 02 03 ff 73 f4 00"),
    (Frame(1, 2, ReqStatus(0)), "40 01 02 02 04 00 81 9d", "00 06 40 01 02 02 04 03 81 9d 00"),
    # the reply to REQ_STATUS: RSP set; ERR_ANG_NO_CHG (0) at the tibia (2), STOP, new
    (
        Frame(
            1,
            2,
            SndStatus(
                0, 3, True, False, ErrorRecord(ErrorCode.ANG_NO_CHG, 0, 2, Severity.STOP, True)
            ),
            reply=True,
        ),
        "60 01 02 0a 05 00 03 01 00 00 00 02 02 01 f4 e9",
        "00 06 60 01 02 0a 05 03 03 01 01 01 06 02 02 01 f4 e9 00",
    ),
    # alpha -1.5708 rad = -15708 = 0xc2a4 as int16
    (
        Frame(5, 9, Dirn(1, -1.5708)),
        "40 05 09 04 06 01 c2 a4 ea 5c",
        "00 0b 40 05 09 04 06 01 c2 a4 ea 5c 00",
    ),
    (Frame(4, 255, Quit()), "40 04 ff 01 07 46 20", "00 08 40 04 ff 01 07 46 20 00"),
    (
        Frame(3, 7, Ack(Instruction.MOVE_LEG), reply=True),
        "60 03 07 01 01 35 8c",
        "00 08 60 03 07 01 01 35 8c 00",
    ),
    # NAK bit: an unknown instruction 0x42 rejected with reason 1
    (
        Frame(3, 8, Nak(0x42, NakReason.UNKNOWN_INSTRUCTION), reply=True),
        "68 03 08 02 42 01 22 b4",
        "00 09 68 03 08 02 42 01 22 b4 00",
    ),
    # broadcast: BCAST set, addr 0; alpha 0.7854 rad = 7854 = 0x1eae
    (
        Frame(0, 10, Dirn(ALL_LEGS, 0.7854), broadcast=True),
        "50 00 0a 04 06 ff 1e ae 69 fc",
        "00 02 50 09 0a 04 06 ff 1e ae 69 fc 00",
    ),
    (Frame(0, 11, Quit(), broadcast=True), "50 00 0b 01 07 b7 19", "00 02 50 06 0b 01 07 b7 19 00"),
]
IDS = [type(f.message).__name__ + ("-bcast" if f.broadcast else "") for f, _, _ in GOLDEN]


@pytest.mark.parametrize(("frame", "raw", "wire"), GOLDEN, ids=IDS)
def test_golden_vector_encodes_and_decodes_both_ways(frame: Frame, raw: str, wire: str) -> None:
    raw_b, wire_b = bytes.fromhex(raw), bytes.fromhex(wire)
    assert ref.crc16_bitwise(raw_b[:-2]) == int.from_bytes(raw_b[-2:], "big")
    assert ref.cobs_encode(raw_b) == wire_b[1:-1]
    assert encode(frame) == wire_b
    assert ref.encode(frame) == wire_b
    assert decode(wire_b) == frame
    assert Decoder().feed(wire_b) == [frame]
