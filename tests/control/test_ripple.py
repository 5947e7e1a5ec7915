import pytest

from hexotica.control.description import Module, Side
from hexotica.control.gait import StepTimeout
from hexotica.control.ripple import RIPPLE_TABLE, Ripple, RippleSide
from tests.control.fake_legs import FakeLeg, drive, six_legs

GROUND = -0.0795  # a foot above this is in the air


def moves(leg: FakeLeg) -> list[int]:
    return [via for _, kind, via in leg.calls if kind == "move" and via is not None]


def find(legs: list[FakeLeg], module: Module, side: Side) -> FakeLeg:
    return next(leg for leg in legs if leg.module is module and leg.side is side)


def test_each_leg_goes_round_its_via_points_in_order() -> None:
    legs = six_legs()
    gait = Ripple(legs, 25)
    drive(gait.handler, 20.0)
    assert gait.cycles >= 2
    for leg in legs:
        seq = moves(leg)
        start = seq.index(2)  # the first lift
        body = seq[start:]
        assert len(body) >= 8, leg
        assert body == ([2, 3, 0, 1] * len(body))[: len(body)], (leg, seq)


def test_one_leg_in_the_air_per_side_at_a_time() -> None:
    legs = six_legs()
    gait = Ripple(legs, 25)
    samples: list[dict[Side, int]] = []

    def look() -> None:
        if gait.phase is not None and gait.phase >= 0:
            up = [leg for leg in legs if leg.position()[2] > GROUND]
            samples.append({s: sum(1 for leg in up if leg.side is s) for s in Side})

    drive(gait.handler, 15.0, look)
    assert samples
    assert all(n <= 1 for s in samples for n in s.values())
    both = sum(1 for s in samples if all(s.values()))
    assert both > 0  # the sides do overlap: half a cycle apart, not one after the other


def test_lift_offs_alternate_sides_rear_to_front_half_a_cycle_apart() -> None:
    legs = six_legs()
    gait = Ripple(legs, 25)
    drive(gait.handler, 20.0)
    lifts = sorted(
        (t, leg.module, leg.side) for leg in legs for t, kind, via in leg.calls
        if kind == "move" and via == 2
    )
    order = [(m, s) for _, m, s in lifts]
    expected = [
        (module, side)
        for right, left in RIPPLE_TABLE
        for (module, half), side in ((right, Side.RIGHT), (left, Side.LEFT))
        if half[0] == 2
    ]
    assert expected == [
        (Module.REAR, Side.RIGHT), (Module.FRONT, Side.LEFT), (Module.MID, Side.RIGHT),
        (Module.REAR, Side.LEFT), (Module.FRONT, Side.RIGHT), (Module.MID, Side.LEFT),
    ]
    assert len(order) >= 12
    assert order == (expected * len(order))[: len(order)]
    # per side, a lift every cycle; the other side's lift falls half way between
    right = [t for t, _, s in lifts if s is Side.RIGHT]
    left = [t for t, _, s in lifts if s is Side.LEFT]
    for a, b, c in zip(right, left, right[1:], strict=False):
        assert a < b < c
        assert 0.25 < (b - a) / (c - a) < 0.75


def test_stance_pushes_at_the_walking_speed_and_the_half_swings_keep_time() -> None:
    gait = Ripple(six_legs(), 20)
    assert gait.stance_speed == 20
    # a phase is a quarter stroke (15 mm at 20 mm/s: 0.75 s); up 90 mm, down 30 mm in one phase
    assert (gait.up_speed, gait.down_speed) == (120, 40)


def test_a_late_leg_is_reported_by_name() -> None:
    legs = six_legs()
    stuck = find(legs, Module.FRONT, Side.LEFT)
    gait = Ripple(legs, 25, step_timeout=2.5)

    def stick() -> None:
        if gait.steps == 3:
            stuck.stuck = True

    with pytest.raises(StepTimeout) as info:
        drive(gait.handler, 30.0, stick)
    assert [name for name, _, _ in info.value.late] == ["FRONT LEFT"]
    assert "ripple" in str(info.value)


def test_polls_stay_within_two_per_side_per_step() -> None:
    legs = six_legs()
    gait = Ripple(legs, 25)
    per_call: list[int] = []
    seen = {"n": 0}

    def look() -> None:
        n = sum(1 for leg in legs for _, kind, _ in leg.calls if kind == "poll")
        per_call.append(n - seen["n"])
        seen["n"] = n

    drive(gait.handler, 10.0, look)
    assert max(per_call[1:]) <= 4


def test_odometry_is_positive_and_about_one_and_a_half_strokes_a_cycle() -> None:
    legs = six_legs()
    gait = Ripple(legs, 25)
    drive(gait.handler, 20.0)
    end = max(e.t for e in gait.log.events)
    dist = gait.log.odometry(0.06, end)
    # duty factor 2/3: each stroke moves the body 6 cm / 4 (four feet on the ground)
    strokes = len(gait.log.strokes())
    assert 0.7 * strokes * 0.015 <= dist <= 1.1 * strokes * 0.015


def test_chk_pos_is_true_only_with_the_rippling_foot_on_the_ground() -> None:
    legs = six_legs()
    gait = Ripple(legs, 25)
    checked: list[tuple[bool, float]] = []  # (chk_pos, the rippling foot's height)
    chk_pos = gait.chk_pos

    async def recording(ripple: RippleSide) -> bool:
        track = ripple.rippling
        answer = await chk_pos(ripple)
        if track is not None:
            ident = (track.leg.module, track.leg.side)
            leg = next(leg for leg in legs if (leg.module, leg.side) == ident)
            checked.append((answer, leg.position()[2]))
        return answer

    gait.chk_pos = recording  # type: ignore[method-assign]
    drive(gait.handler, 20.0)
    assert gait.cycles >= 2  # the raised halves still end their phases
    landed = [z for answer, z in checked if answer]
    assert len(landed) >= 12  # every swing came down
    assert all(z <= GROUND for z in landed)
    # and at the top of the up half it said False, in the air
    assert any(not answer and z > GROUND for answer, z in checked)
