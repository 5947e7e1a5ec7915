import asyncio
import math

import pytest

from hexotica.control.description import Side
from hexotica.devices import JointFault
from hexotica.proto import ErrorCode, Severity
from hexotica.runtime import run_virtual
from tests.rigs import make_legs


def dist(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return math.dist(a, b)


def test_each_via_point_is_reached_in_the_plant_within_its_time_bound() -> None:
    async def main() -> None:
        rig = make_legs(1)
        rig.handlers.start()
        leg = rig.legs[0]
        speed = 100.0  # mm/s
        for via in (0, 1, 2, 3, 0):
            target = leg.adj_via_pts[via]
            bound = dist(rig.true_foot(0), target) / (speed / 1000) + 0.3
            assert leg.start_move(via, speed)
            took = await rig.until(lambda: leg.in_pos, bound)
            assert took <= bound, f"via {via} not reached in {bound:.2f} s"
            assert not leg.moving  # a MOVE ends braked, in position
            # Decided by the pots: the real foot is there too, within tolerance plus about
            # one pot count at the leg's reach (the pots are 8-bit).
            assert dist(rig.true_foot(0), target) < leg.tolerance + 0.002
            assert leg.errors.record.severity == Severity.NONE
        await rig.handlers.stop()

    run_virtual(main())


def test_a_leg_that_cannot_get_there_is_never_in_position() -> None:
    async def main() -> None:
        rig = make_legs(1)
        rig.handlers.start()
        leg = rig.legs[0]
        # The femur's motor is dead: the reference arrives, the pots do not follow.
        rig.joints[0][1].inject(JointFault.DEAD_MOTOR)
        leg.start_move(2, 100)
        assert await rig.until(lambda: leg.in_pos, 2.0) == math.inf
        assert leg.errors.record.num == ErrorCode.ANG_NO_CHG
        await rig.handlers.stop()

    run_virtual(main())


def test_stepping_visits_the_via_points_in_order_at_the_commanded_speed() -> None:
    async def main() -> None:
        rig = make_legs(1)
        rig.handlers.start()
        leg = rig.legs[0]
        leg.start_stepping(100)
        visits: list[tuple[int, float]] = []
        for _ in range(9):
            before = leg.target_ndx
            took = await rig.until(lambda b=before: leg.target_ndx != b, 2.0)  # type: ignore[misc]
            visits.append((leg.target_ndx, took))
        order = [v for v, _ in visits]
        assert order == [(order[0] + k) % 4 for k in range(9)]
        # After the first step, each leg of the path takes its length / speed, give or take
        # the PD's lag: 60 mm strokes 0.6 s, 30 mm lifts 0.3 s.
        for via, took in visits[1:]:
            prev = leg.adj_via_pts[(via - 1) % 4]
            start = leg.adj_via_pts[(via - 2) % 4]
            expected = dist(start, prev) / 0.1
            assert took == pytest.approx(expected, abs=0.08)
        assert leg.errors.record.severity == Severity.NONE
        await rig.handlers.stop()

    run_virtual(main())


def test_a_stepping_leg_reports_each_via_point_it_reaches_in_position() -> None:
    async def main() -> None:
        rig = make_legs(1)
        rig.handlers.start()
        leg = rig.legs[0]
        leg.start_stepping(100)
        first = leg.via_ndx
        assert (leg.in_pos, leg.moving) == (False, True)
        reports: list[tuple[int, float]] = []  # (via reported in position, foot's distance)
        for _ in range(5):
            before = (leg.via_ndx, leg.in_pos)
            took = await rig.until(lambda b=before: (leg.via_ndx, leg.in_pos) != b, 2.0)  # type: ignore[misc]
            assert took < 2.0
            assert (leg.in_pos, leg.moving) == (True, True)  # there, and carrying on
            reports.append((leg.via_ndx, dist(rig.true_foot(0), leg.adj_via_pts[leg.via_ndx])))
            # it stays observable while the foot travels on: a master polling at 10 Hz sees it
            await asyncio.sleep(0.1)
            assert (leg.via_ndx, leg.in_pos) == (reports[-1][0], True)
            assert leg.target_ndx == (leg.via_ndx + 1) % 4
        assert [v for v, _ in reports] == [(first + k) % 4 for k in range(5)]
        assert all(d < leg.tolerance + 0.002 for _, d in reports)
        await rig.handlers.stop()

    run_virtual(main())


def test_a_refused_move_clears_in_position() -> None:
    async def main() -> None:
        rig = make_legs(1)
        rig.handlers.start()
        leg = rig.legs[0]
        assert leg.start_move(0, 100)
        assert await rig.until(lambda: leg.in_pos, 2.0) < 2.0
        leg.adj_via_pts[2] = (0.30, 0.0, -0.05)  # beyond the leg's reach
        assert not leg.start_move(2, 100)
        # the leg was told 2, is not there and not moving: never "at via 2, in position"
        assert (leg.via_ndx, leg.in_pos, leg.moving) == (2, False, False)
        assert leg.errors.record.num == ErrorCode.POS_OUT_OF_RNG
        await asyncio.sleep(0.2)
        assert not leg.in_pos
        await rig.handlers.stop()

    run_virtual(main())


def test_direction_of_travel_turns_the_via_points_mirrored_per_side() -> None:
    async def main() -> None:
        rig = make_legs(2)
        right, left = rig.legs
        assert (right.side, left.side) == (Side.RIGHT, Side.LEFT)
        for leg in rig.legs:
            leg.adjust_via_points(math.pi / 2)  # walk to the body's left
        ox = right.offset[0]
        # Via 0 (touch-down, ahead of the stance) moves toward the direction of travel: body
        # left is inward (-x) for a right leg and outward (+x) for a left leg.
        assert right.adj_via_pts[0][0] - ox == pytest.approx(-0.03)
        assert left.adj_via_pts[0][0] - ox == pytest.approx(0.03)
        for leg in rig.legs:
            assert leg.adj_via_pts[0][1] == pytest.approx(leg.offset[1])
            # heights are untouched
            assert [p[2] for p in leg.adj_via_pts] == [p[2] for p in leg.via_pts]

    run_virtual(main())


def test_direction_change_while_moving_retargets_and_is_reached() -> None:
    async def main() -> None:
        rig = make_legs(1)
        rig.handlers.start()
        leg = rig.legs[0]
        leg.start_move(0, 80)
        await rig.until(lambda: False, 0.2)
        leg.adjust_via_points(0.5)
        assert leg.des_pos == leg.adj_via_pts[0]
        assert await rig.until(lambda: leg.in_pos, 2.0) < 2.0
        assert dist(rig.true_foot(0), leg.adj_via_pts[0]) < leg.tolerance + 0.002
        await rig.handlers.stop()

    run_virtual(main())


def test_desired_velocity_heads_to_the_target_and_back_onto_the_course() -> None:
    async def main() -> None:
        rig = make_legs(1)
        leg = rig.legs[0]
        leg.speed = 0.1
        leg.start_pos = (0.10, 0.03, -0.08)
        leg.des_pos = (0.10, -0.03, -0.08)
        # Put the reference 5 mm above the course's middle.
        res = leg.geometry
        from hexotica.control.kinematics import inverse

        leg.jt_angle = [float(x) for x in inverse(res, (0.10, 0.0, -0.075)).q]
        vx, vy, vz = leg.desired_velocity(0.01)
        assert vy < -0.09  # mostly toward the target
        # Toward the target alone would be (0, -0.0986, -0.0164); the course term pulls down more.
        assert vz < -0.0164 - 0.04
        assert abs(vx) < 1e-9

    run_virtual(main())


def test_joint_speed_check_scales_down_and_latches_a_warning() -> None:
    async def main() -> None:
        rig = make_legs(1)
        leg = rig.legs[0]
        leg.des_jvel = [4.0, -1.0, 0.5]
        assert leg.command_joint_velocities()  # a WARNING does not stop the leg
        assert leg.des_jvel == pytest.approx([3.0, -0.75, 0.375])
        rec = leg.errors.record
        assert (rec.num, rec.angle, rec.severity) == (ErrorCode.MTR_SPD_LTD, 0, Severity.WARNING)

    run_virtual(main())


def test_unreachable_target_latches_position_out_of_range_and_does_not_move() -> None:
    async def main() -> None:
        rig = make_legs(1)
        leg = rig.legs[0]
        leg.adj_via_pts[2] = (0.30, 0.0, -0.05)  # beyond the leg's reach
        assert not leg.start_move(2, 100)
        assert leg.errors.record.num == ErrorCode.POS_OUT_OF_RNG
        assert not leg.moving

    run_virtual(main())


def test_stop_brakes_every_motor_and_clears_the_flags() -> None:
    async def main() -> None:
        rig = make_legs(1)
        rig.handlers.start()
        leg = rig.legs[0]
        leg.start_stepping(100)
        await rig.until(lambda: False, 0.3)
        assert not any(j.braked for j in rig.joints[0])
        leg.stop()
        assert all(j.braked for j in rig.joints[0])
        assert not leg.moving
        assert leg.des_jvel == [0.0, 0.0, 0.0]
        await rig.handlers.stop()

    run_virtual(main())


def test_adjusting_the_desired_position_shifts_the_target() -> None:
    async def main() -> None:
        leg = make_legs(1).legs[0]
        leg.set_desired_position((0.1, 0.0, -0.07))
        leg.adjust_desired_position((0.01, -0.02, 0.005))
        assert leg.des_pos == pytest.approx((0.11, -0.02, -0.065))
        assert leg.inverse_kinematics() is not None

    run_virtual(main())
