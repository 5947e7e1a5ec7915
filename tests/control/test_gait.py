import pytest

from hexotica.control.gait import Paths, foot_speed
from hexotica.control.gait_log import GaitLog
from hexotica.control.leg_info import LegErrorLatched
from hexotica.control.tripod import Tripod
from hexotica.proto import ErrorCode, ErrorRecord, Severity
from tests.control.fake_legs import FakeLeg, drive, six_legs


def log_of(rows: list[tuple[float, int, str, int]], legs: int = 3) -> GaitLog:
    log = GaitLog([f"leg{i}" for i in range(legs)])
    for t, leg, kind, via in rows:
        log.add(t, leg, kind, via, 50)
    return log


def test_three_feet_pushing_one_stroke_move_the_body_one_stroke() -> None:
    rows = [(0.0, i, "reached", 0) for i in range(3)]
    rows += [(1.0, i, "move", 1) for i in range(3)] + [(2.0, i, "reached", 1) for i in range(3)]
    log = log_of(rows)
    assert log.odometry(0.06, 3.0) == pytest.approx(0.06)
    series = log.odometry_series(0.06, 3.0)
    assert series[0] == (0.0, 0.0)
    assert series[-1][1] == pytest.approx(0.06)


def test_feet_standing_still_on_the_ground_share_the_push() -> None:
    # two feet push a stroke while a third stands: the rigid body moves 2/3 of a stroke
    rows = [(0.0, i, "reached", 0) for i in range(3)]
    rows += [(1.0, i, "move", 1) for i in range(2)] + [(2.0, i, "reached", 1) for i in range(2)]
    assert log_of(rows).odometry(0.06, 3.0) == pytest.approx(0.04)


def test_a_stroke_under_way_counts_at_its_commanded_speed() -> None:
    rows = [(0.0, 0, "reached", 0), (1.0, 0, "move", 1)]
    # 50 mm/s for 0.5 s, one foot on the ground
    assert log_of(rows, 1).odometry(0.06, 1.5) == pytest.approx(0.025)
    # overdue: the whole stroke, no more
    assert log_of(rows, 1).odometry(0.06, 9.0) == pytest.approx(0.06)


def test_a_swing_and_a_start_up_move_are_not_strokes() -> None:
    rows = [(0.0, 0, "move", 1), (1.0, 0, "reached", 1), (1.5, 0, "move", 2),
            (2.0, 0, "reached", 2), (2.0, 0, "move", 3), (3.0, 0, "reached", 3),
            (3.0, 0, "move", 0), (4.0, 0, "reached", 0)]
    log = log_of(rows, 1)
    assert log.strokes() == []
    assert log.odometry(0.06, 5.0) == 0.0
    assert [s for _, _, s in log.segments(5.0)[0]] == ["idle", "stance", "swing", "stance"]


def test_paths_of_the_packaged_via_points_and_foot_speeds() -> None:
    vias = [(0.10, 0.03, -0.08), (0.10, -0.03, -0.08), (0.10, -0.03, -0.05), (0.10, 0.03, -0.05)]
    p = Paths.of(vias)
    assert (p.stance, p.lift, p.forward, p.lower) == pytest.approx((0.06, 0.03, 0.06, 0.03))
    assert p.swing == pytest.approx(0.12)
    assert [foot_speed(x) for x in (0.2, 50.4, 300)] == [1, 50, 255]


class Faulty(FakeLeg):
    """Reports a STOP error once, at its first poll after ``at`` seconds."""

    fault_at = 1.5
    fired = False

    async def in_position(self) -> bool:
        if not self.fired and self._now() >= self.fault_at:
            self.fired = True
            self.via_before = self.via
            self.stuck = True  # it stopped
            raise LegErrorLatched(
                self.slave, self.leg,
                ErrorRecord(int(ErrorCode.ANG_NO_CHG), self.leg, 1, Severity.STOP, True),
            )
        return await super().in_position()

    async def resume(self) -> None:
        self.stuck = False
        await super().resume()


def test_a_reported_stop_error_is_resumed_and_the_walk_goes_on() -> None:
    legs = six_legs()
    bad = Faulty(None, 1, 0, legs[0].side, legs[0].module)
    legs[0] = bad
    gait = Tripod(legs, 50)
    drive(gait.handler, 8.0)
    assert bad.fired
    assert [(name, rec.num) for _, name, rec in gait.faults] == [("FRONT RIGHT", 0)]
    assert any(kind == "resume" for _, kind, _ in bad.calls)
    assert gait.cycles >= 2


def test_a_fatal_error_is_not_the_gaits_to_resume() -> None:
    legs = six_legs()

    class Fatal(FakeLeg):
        async def in_position(self) -> bool:
            raise LegErrorLatched(
                self.slave, self.leg,
                ErrorRecord(int(ErrorCode.ANG_NO_CHG), self.leg, 1, Severity.FATAL, True),
            )

    legs[2] = Fatal(None, 2, 0, legs[2].side, legs[2].module)
    with pytest.raises(LegErrorLatched):
        drive(Tripod(legs, 50).handler, 2.0)
