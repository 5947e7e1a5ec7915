"""TEMPORARY stand-ins for hexotica.proto's Severity, ErrorCode and ErrorRecord (INTERFACES.md).

Deleted once the proto branch is on main; hexotica.control.errors then imports them from
hexotica.proto (a one-line change).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import ClassVar


class Severity(IntEnum):
    NONE = 0
    WARNING = 1
    STOP = 2
    FATAL = 3


class ErrorCode(IntEnum):
    ANG_NO_CHG = 0
    ANG_CHG_NO_CMD = 1
    ANG_OUT_OF_RNG = 2
    MTR_SPD_LTD = 10
    POS_OUT_OF_RNG = 20


@dataclass(frozen=True)
class ErrorRecord:
    num: int
    leg: int
    angle: int
    severity: Severity
    new: bool
    NONE: ClassVar[ErrorRecord]


ErrorRecord.NONE = ErrorRecord(0, 0, 0, Severity.NONE, False)
