import pytest

from hexotica.control.description import Module, Side
from hexotica.control.gait import StepTimeout
from hexotica.control.tripod import Tripod
from tests.control.fake_legs import FakeLeg, drive, six_legs

GROUND = -0.0795  # a foot above this is in the air


def moves(leg: FakeLeg) -> list[int]:
    return [via for _, kind, via in leg.calls if kind == "move" and via is not None]


def tripod_of(leg: FakeLeg) -> Side:
    return leg.side if leg.module is not Module.MID else (
        Side.LEFT if leg.side is Side.RIGHT else Side.RIGHT)


def test_each_leg_visits_its_via_points_in_the_tables_order() -> None:
    legs = six_legs()
    gait = Tripod(legs, 50)
    drive(gait.handler, 12.0)
    assert gait.cycles >= 3
    for leg in legs:
        seq = moves(leg)
        if tripod_of(leg) is Side.RIGHT:  # start ahead, push first
            assert seq[0] == 0
            body = seq[1:]
            pattern = [1, 2, 3, 0]
        else:  # start behind, swing first
            assert seq[0] == 1
            body = seq[1:]
            pattern = [2, 3, 0, 1]
        assert len(body) >= 8
        assert body == (pattern * len(body))[: len(body)], leg


def test_the_tripods_are_never_in_the_air_together_and_move_in_step() -> None:
    legs = six_legs()
    gait = Tripod(legs, 60)
    airborne: list[set[Side]] = []

    def look() -> None:
        if gait.phase is not None and gait.phase >= 0:  # the start-up lowers every foot
            airborne.append({tripod_of(leg) for leg in legs if leg.position()[2] > GROUND})

    drive(gait.handler, 10.0, look)
    assert all(len(s) <= 1 for s in airborne)
    assert sum(1 for s in airborne if s) > len(airborne) // 3  # it did swing, a lot
    for tripod in gait.tripods:
        times = [
            [(round(t, 9), via) for t, kind, via in next(
                leg for leg in legs if leg.module is tr.leg.module and leg.side is tr.leg.side
            ).calls if kind == "move"]
            for tr in tripod.legs
        ]
        # the three legs of a tripod are sent the same via points in the same handler step
        assert [[v for _, v in x] for x in times[1:]] == [[v for _, v in times[0]]] * 2
        for a, b in zip(times[0], times[2], strict=True):
            assert abs(a[0] - b[0]) < 0.02


def test_speeds_stance_at_the_walking_speed_swing_twice_as_fast() -> None:
    legs = six_legs()
    gait = Tripod(legs, 40)
    assert (gait.stance_speed, gait.swing_speed) == (40, 80)
    drive(gait.handler, 6.0)
    speeds = {(leg.via, leg.speed) for leg in legs}
    assert all(s == (40 if v == 1 else 80) for v, s in speeds)


def test_a_stuck_leg_times_the_phase_out_and_is_named() -> None:
    legs = six_legs()
    stuck = next(leg for leg in legs if leg.module is Module.MID and leg.side is Side.LEFT)
    gait = Tripod(legs, 50, step_timeout=3.0)
    def stick() -> None:
        if gait.steps == 2:
            stuck.stuck = True

    with pytest.raises(StepTimeout) as info:
        drive(gait.handler, 20.0, stick)
    exc = info.value
    assert [name for name, _, _ in exc.late] == ["MID LEFT"]
    assert "MID LEFT" in str(exc)
    assert "tripod" in str(exc)
    assert exc.late[0][2] > 3.0
    assert gait.steps == 2


def test_a_step_polls_each_tripod_at_most_until_its_first_leg_not_there() -> None:
    legs = six_legs()
    gait = Tripod(legs, 50)
    per_call: list[int] = []
    count = {"n": 0}

    def polls() -> int:
        return sum(1 for leg in legs for _, kind, _ in leg.calls if kind == "poll")

    def look() -> None:
        n = polls()
        per_call.append(n - count["n"])
        count["n"] = n

    drive(gait.handler, 6.0, look)
    assert max(per_call) <= 6
    # mostly one unanswered poll per tripod: well under six per step on average
    assert sum(per_call) / len(per_call) < 2.5


def test_odometry_counts_one_stroke_per_tripod_stance() -> None:
    legs = six_legs()
    gait = Tripod(legs, 50)
    drive(gait.handler, 10.0)
    end = max(e.t for e in gait.log.events)
    dist = gait.log.odometry(0.06, end)
    strokes = len(gait.log.strokes())
    # three legs per stroke phase, each stroke pushing the body 6 cm: strokes/3 * 6 cm, a
    # little less where both tripods stand on the ground together, plus the stroke under way
    assert 0.8 * strokes / 3 * 0.06 <= dist <= (strokes + 3) / 3 * 0.06 + 1e-9
    assert strokes >= 3 * gait.steps - 3


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="speed"):
        Tripod(six_legs(), 0)
    with pytest.raises(KeyError, match="FRONT RIGHT"):
        Tripod(six_legs()[1:], 50)
