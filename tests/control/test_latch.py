from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from hexotica.control.latch import SEVERITY, ErrorLatch, display
from hexotica.proto import ErrorCode, ErrorRecord, Severity

codes = st.sampled_from(list(ErrorCode))
severities = st.sampled_from([Severity.WARNING, Severity.STOP, Severity.FATAL])


def test_table_11_severities() -> None:
    # the seed's Table 11, and one code of ours (docs/protocol.md): the control loop died
    assert SEVERITY == {
        ErrorCode.ANG_NO_CHG: Severity.STOP,
        ErrorCode.ANG_CHG_NO_CMD: Severity.STOP,
        ErrorCode.ANG_OUT_OF_RNG: Severity.STOP,
        ErrorCode.MTR_SPD_LTD: Severity.WARNING,
        ErrorCode.POS_OUT_OF_RNG: Severity.STOP,
        ErrorCode.CTL_LOOP_FAILED: Severity.FATAL,
    }
    assert [int(s) for s in Severity] == [0, 1, 2, 3]
    assert [int(c) for c in ErrorCode] == [0, 1, 2, 10, 20, 30]


def test_equal_severity_does_not_replace_the_first() -> None:
    latch = ErrorLatch()
    assert latch.notify(ErrorCode.ANG_NO_CHG, 1, 2)
    assert not latch.notify(ErrorCode.POS_OUT_OF_RNG, 0, 0)
    assert latch.record == ErrorRecord(0, 1, 2, Severity.STOP, True)


def test_more_severe_replaces_and_less_severe_is_dropped() -> None:
    latch = ErrorLatch()
    latch.notify(ErrorCode.MTR_SPD_LTD, 0, 1)
    assert latch.notify(ErrorCode.ANG_OUT_OF_RNG, 0, 2)
    assert not latch.notify(ErrorCode.MTR_SPD_LTD, 0, 0)
    assert latch.record.num == ErrorCode.ANG_OUT_OF_RNG
    assert latch.stops_motion


def test_report_clears_new_and_a_later_motion_command_clears_a_stop() -> None:
    latch = ErrorLatch()
    latch.notify(ErrorCode.ANG_NO_CHG, 0, 1)
    assert not latch.motion_command()  # not yet reported: stays, leg stays stopped
    assert latch.report().new
    assert not latch.report().new
    assert latch.motion_command()
    assert latch.record == ErrorRecord.NONE


def test_fatal_is_never_cleared_by_motion_commands_only_by_clear() -> None:
    latch = ErrorLatch()
    latch.notify(ErrorCode.ANG_CHG_NO_CMD, 1, 0, Severity.FATAL)
    latch.report()
    assert not latch.motion_command()
    assert latch.fatal
    latch.clear()
    assert latch.record == ErrorRecord.NONE


def test_display_is_one_readable_line() -> None:
    latch = ErrorLatch()
    assert latch.display() == "no error"
    latch.notify(ErrorCode.ANG_NO_CHG, 1, 2)
    line = latch.display()
    assert "\n" not in line
    assert line == (
        "STOP: ERR_ANG_NO_CHG (motor signal sent but joint angle is not changing) on leg 1 tibia,"
        " new"
    )
    assert "unknown" in display(ErrorRecord(99, 0, 7, Severity.WARNING, False))


class LatchingRules(RuleBasedStateMachine):
    """The latch against a model written straight from PROTOCOL.md section 4."""

    def __init__(self) -> None:
        super().__init__()
        self.latch = ErrorLatch()
        self.model: ErrorRecord = ErrorRecord.NONE
        self.history: list[ErrorRecord] = []  # every notification since the last clear

    @rule(code=codes, leg=st.integers(0, 5), angle=st.integers(0, 2), sev=severities | st.none())
    def notify(self, code: ErrorCode, leg: int, angle: int, sev: Severity | None) -> None:
        effective = SEVERITY[code] if sev is None else sev
        stored = self.latch.notify(code, leg, angle, sev)
        assert stored == (effective > self.model.severity)
        if stored:
            self.model = ErrorRecord(int(code), leg, angle, effective, True)
        self.history.append(ErrorRecord(int(code), leg, angle, effective, True))

    @rule()
    def report(self) -> None:
        assert self.latch.report() == self.model
        if self.model.new:
            self.model = ErrorRecord(
                self.model.num, self.model.leg, self.model.angle, self.model.severity, False
            )

    @rule()
    def motion_command(self) -> None:
        may_move = self.latch.motion_command()
        m = self.model
        if m.severity in (Severity.WARNING, Severity.STOP) and not m.new:
            self.model = ErrorRecord.NONE
            self.history.clear()
        assert may_move == (self.model.severity < Severity.STOP)

    @precondition(lambda self: self.model.severity > Severity.NONE)
    @rule()
    def clear(self) -> None:
        self.latch.clear()
        self.model = ErrorRecord.NONE
        self.history.clear()

    @invariant()
    def matches_model(self) -> None:
        assert self.latch.record == self.model

    @invariant()
    def holds_the_first_of_the_most_severe(self) -> None:
        if self.history and self.model.severity != Severity.NONE:
            top = max(r.severity for r in self.history)
            first = next(r for r in self.history if r.severity == top)
            assert (self.model.num, self.model.leg, self.model.angle) == (
                first.num,
                first.leg,
                first.angle,
            )

    @invariant()
    def stops_motion_iff_stop_or_fatal(self) -> None:
        assert self.latch.stops_motion == (self.model.severity >= Severity.STOP)


TestLatchingRules = LatchingRules.TestCase
