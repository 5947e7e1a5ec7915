"""ERROR.LIB: the latched error of a leg, and the rules that keep, report and clear it.

Theory of operation
-------------------
The seed keeps one ``error_struct`` (error_num, leg, angle, severity, new) and lets an error in
only if it is *more* severe than the one held: the first error of a severity wins, a later one
of equal or lower severity is dropped, so the root cause is what gets reported. PROTOCOL.md
section 4 adds the bus rules implemented here:

- reporting the error (in SND_STATUS) clears its ``new`` flag;
- a WARNING or STOP is cleared by the next motion command (MOVE_LEG, START_LEG) for the leg
  that arrives *after* it was reported, so an error the master never saw is never lost;
- a FATAL error is never cleared over the bus: only :meth:`ErrorLatch.clear` (error_clear, a
  local call, i.e. a restart) removes it, and motion commands are refused meanwhile;
- STOP and FATAL stop the leg (the leg controller asks :attr:`ErrorLatch.stops_motion`).

Ours, where the seed and PROTOCOL.md are silent: each leg has its own latch (the seed had one
per processor; one per leg keeps SND_STATUS for leg 0 from reporting leg 1's error), and a
WARNING is cleared like a STOP (otherwise a warning latched once would hide every later one of
its severity forever).
"""

from __future__ import annotations

from dataclasses import replace

from hexotica.proto import ErrorCode, ErrorRecord, Severity

#: seed Table 11: each error's severity
SEVERITY: dict[ErrorCode, Severity] = {
    ErrorCode.ANG_NO_CHG: Severity.STOP,
    ErrorCode.ANG_CHG_NO_CMD: Severity.STOP,
    ErrorCode.ANG_OUT_OF_RNG: Severity.STOP,
    ErrorCode.MTR_SPD_LTD: Severity.WARNING,
    ErrorCode.POS_OUT_OF_RNG: Severity.STOP,
    ErrorCode.CTL_LOOP_FAILED: Severity.FATAL,  # ours: the slave's control loop died
}

#: seed Table 11: each error's description
DESCRIPTION: dict[ErrorCode, str] = {
    ErrorCode.ANG_NO_CHG: "motor signal sent but joint angle is not changing",
    ErrorCode.ANG_CHG_NO_CMD: "no motor signal but joint angle is changing",
    ErrorCode.ANG_OUT_OF_RNG: "joint angle out of range",
    ErrorCode.MTR_SPD_LTD: "motor command speed limited",
    ErrorCode.POS_OUT_OF_RNG: "leg position is out of range",
    ErrorCode.CTL_LOOP_FAILED: "the slave's control loop stopped on an error",
}

JOINT_NAMES = ("coxa", "femur", "tibia")
#: ``angle`` of an error that is no joint's (ERR_CTL_LOOP_FAILED)
NO_JOINT = 0xFF


class ErrorLatch:
    """One leg's ``error_struct`` and the ERROR.LIB functions over it."""

    __slots__ = ("_record",)

    def __init__(self) -> None:
        self._record = ErrorRecord.NONE

    @property
    def record(self) -> ErrorRecord:
        """The latched error as it stands (``ErrorRecord.NONE`` when clear); does not report."""
        return self._record

    @property
    def severity(self) -> Severity:
        return self._record.severity

    @property
    def stops_motion(self) -> bool:
        """True while a STOP or FATAL error is latched: the leg must not move."""
        return self._record.severity >= Severity.STOP

    @property
    def fatal(self) -> bool:
        return self._record.severity == Severity.FATAL

    def clear(self) -> None:
        """Forget any latched error, FATAL included (seed ``error_clear``)."""
        self._record = ErrorRecord.NONE

    def notify(
        self, num: ErrorCode, leg: int, angle: int, severity: Severity | None = None
    ) -> bool:
        """Latch an error if it is more severe than the one held (seed ``error_notify``).

        ``severity`` defaults to Table 11's for ``num``; ``angle`` is the joint index. Returns
        whether the error was stored. Equal severity never replaces: the first one stays.
        """
        sev = SEVERITY[num] if severity is None else Severity(severity)
        if sev <= self._record.severity:
            return False
        self._record = ErrorRecord(num=int(num), leg=leg, angle=angle, severity=sev, new=True)
        return True

    def report(self) -> ErrorRecord:
        """The latched error for SND_STATUS, clearing its ``new`` flag (seed ``error_report``)."""
        rec = self._record
        if rec.new:
            self._record = replace(rec, new=False)
        return rec

    def motion_command(self) -> bool:
        """Apply PROTOCOL.md's clearing rule for a MOVE_LEG / START_LEG on this leg.

        A reported (not new) WARNING or STOP is cleared. Returns whether the leg may move:
        False while a FATAL error, or a STOP not yet reported, stays latched.
        """
        rec = self._record
        if rec.severity in (Severity.WARNING, Severity.STOP) and not rec.new:
            self._record = ErrorRecord.NONE
        return not self.stops_motion

    def display(self) -> str:
        """One readable line describing the latched error (seed ``error_display``)."""
        return display(self._record)


def display(rec: ErrorRecord) -> str:
    """One readable line for an error record, e.g. as received in SND_STATUS."""
    if rec.severity == Severity.NONE:
        return "no error"
    try:
        code = ErrorCode(rec.num)
        what = f"ERR_{code.name} ({DESCRIPTION[code]})"
    except ValueError:
        what = f"error {rec.num} (unknown)"
    joint = (
        JOINT_NAMES[rec.angle] if 0 <= rec.angle < 3
        else "" if rec.angle == NO_JOINT else f"joint {rec.angle}"
    )
    new = ", new" if rec.new else ""
    return f"{rec.severity.name}: {what} on leg {rec.leg}{' ' if joint else ''}{joint}{new}"
