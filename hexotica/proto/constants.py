"""Wire constants of PROTOCOL.md, named after the spec (wsproto style: one ``#:`` note each)."""

from enum import IntEnum, StrEnum

#: ``ctl`` bits 7-6: the protocol version this package speaks.
VERSION = 1
#: ``leg`` value meaning "every leg that the slave drives" (START_LEG, STOP_LEG, DIRN only).
ALL_LEGS = 0xFF
#: Largest payload, in bytes: the seed's ``msg_struct`` holds 40 characters.
MAX_PAYLOAD = 40
#: Scale of ``MSG_DIRN``'s alpha on the wire: an int16 in units of 1e-4 rad.
ALPHA_UNITS_PER_RAD = 10_000


class Instruction(IntEnum):
    """``payload[0]``: the seed's Table 12."""

    #: master -> slave: move one leg to a via point (0..3) at a foot speed (mm/s)
    MOVE_LEG = 0x01
    #: master -> slave: start stepping through the via points at a speed
    START_LEG = 0x02
    #: master -> slave: stop the leg
    STOP_LEG = 0x03
    #: master -> slave: ask for the leg's status (answered by SND_STATUS, not ACK)
    REQ_STATUS = 0x04
    #: slave -> master: the leg's status and its latched error record
    SND_STATUS = 0x05
    #: master -> slave: set the direction of travel, alpha
    DIRN = 0x06
    #: master -> slave: quit executing
    QUIT = 0x07


class NakReason(IntEnum):
    """``payload[1]`` of a NAK, and the reason carried by :class:`~hexotica.proto.Invalid`."""

    #: the instruction byte is not one this side accepts in that direction
    UNKNOWN_INSTRUCTION = 1
    #: the slave drives no leg with that number
    NO_SUCH_LEG = 2
    #: a value out of range, or a payload of the wrong length
    BAD_VALUE = 3
    #: refused: a FATAL error is latched on that leg (cleared only by a restart)
    FATAL_LATCHED = 4


class Severity(IntEnum):
    """ERROR.LIB severities (seed Table 10); an error is latched only if more severe."""

    #: no error reported
    NONE = 0
    #: reported, motion continues
    WARNING = 1
    #: reported, leg motion stopped; cleared by the next motion command after it was reported
    STOP = 2
    #: reported, leg motion stopped; never cleared over the bus
    FATAL = 3


class ErrorCode(IntEnum):
    """ERROR.LIB error numbers (seed Table 11); ``err_num`` on the wire may be any byte."""

    #: motor signal sent but the joint angle is not changing (STOP)
    ANG_NO_CHG = 0
    #: no motor signal but the joint angle is changing (STOP)
    ANG_CHG_NO_CMD = 1
    #: joint angle out of range (STOP)
    ANG_OUT_OF_RNG = 2
    #: motor command speed limited (WARNING)
    MTR_SPD_LTD = 10
    #: leg position out of range (STOP)
    POS_OUT_OF_RNG = 20
    #: ours, not the seed's: the slave's control loop (leg_handler / leg_handler_pid) died;
    #: latched FATAL on every leg of the slave, ``angle`` 0xFF (no joint). Until it restarts.
    CTL_LOOP_FAILED = 30


class DropReason(StrEnum):
    """Why the decoder dropped a frame at the framing layer (nobody replies to these)."""

    #: the bytes between two delimiters are not valid COBS
    COBS = "cobs"
    #: ``len`` outside 1..40, or not equal to the payload bytes present (truncation, splices)
    LENGTH = "length"
    #: CRC-16/CCITT-FALSE mismatch
    CRC = "crc"
    #: ``ctl`` bits 7-6 are not ``01``
    VERSION = "version"
    #: ``ctl`` bits 2-0 are not 0
    RESERVED = "reserved"
    #: both RSP and BCAST set, or NAK set on a frame that is not a reply
    FLAGS = "flags"
    #: a unicast request or a reply with addr 0, or a broadcast with addr other than 0
    ADDRESS = "address"
    #: more non-zero bytes in a row than the longest frame's encoding; discarded to the next 0x00
    OVERFLOW = "overflow"
