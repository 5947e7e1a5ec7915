"""The shifting wave's plans (control/shift_plan.py, control/shift.py): the packaged table is
what the linear programs find, every plan keeps its margin inside the feet's circles, and the
gait tick looks the packaged description's plan up instead of searching."""

from __future__ import annotations

import itertools
import json
import math
from importlib import resources

import pytest

from hexotica.control import body, description, shift, shift_plan
from hexotica.control.shift_plan import MARGIN_ONE, MARGIN_TWO, ShiftPlan, replay

DESC = description.load()
IDS = [leg for spec in DESC.slaves for leg in spec.legs]
CENTRES = [body.stance_centre(DESC, i)[:2] for i in IDS]
RADIUS = 0.03
TABLE = json.loads(resources.files("hexotica").joinpath(shift_plan.TABLE).read_text("utf-8"))
LOST = [*itertools.combinations(range(6), 1), *itertools.combinations(range(6), 2)]


def _keep(lost: tuple[int, ...]) -> list[int]:
    return [i for i in range(6) if i not in lost]


def test_the_table_is_for_the_packaged_description_and_every_one_and_two_lost_legs() -> None:
    assert TABLE["radius"] == pytest.approx(RADIUS)
    assert all(math.dist(a, b) < 1e-12 for a, b in zip(TABLE["centres"], CENTRES, strict=True))
    for section in ("plans", "left"):
        assert sorted(TABLE[section]) == sorted(",".join(map(str, _keep(lost))) for lost in LOST)


@pytest.mark.parametrize("section", ["plans", "left"])
@pytest.mark.parametrize("lost", LOST)
def test_the_table_is_what_the_linear_programs_find(lost: tuple[int, ...], section: str) -> None:
    pytest.importorskip("scipy")
    keep = _keep(lost)
    doc = TABLE[section][",".join(map(str, keep))]
    margin = MARGIN_ONE if len(lost) == 1 else MARGIN_TWO
    if doc is None:  # no order walks: all of them are tried again
        heading = "forward" if section == "plans" else section
        assert shift_plan.optimal_plan(CENTRES, keep, RADIUS, margin, heading=heading) is None
        return
    again = shift_plan.recompute(CENTRES, RADIUS, doc["how"], margin)
    assert again is not None
    assert again.to_json() == doc


@pytest.mark.parametrize("lost", LOST)
def test_every_tabulated_plan_keeps_its_margin_with_every_foot_in_its_circle(
        lost: tuple[int, ...]) -> None:
    keep = _keep(lost)
    found, plan = shift_plan.tabulated(CENTRES, keep, RADIUS)
    assert found
    if plan is None:
        return
    checked, reach = replay(plan, CENTRES, RADIUS, cycles=5)
    assert reach <= RADIUS + 2e-6
    assert checked.margin >= (MARGIN_ONE if len(lost) == 1 else MARGIN_TWO)
    assert checked.travel > 0.02  # m per cycle
    assert abs(shift_plan.drift(checked)) < 0.001  # straight ahead
    assert sorted(p.leg for p in plan.cycle) == keep  # every leg swings once a cycle


def test_every_single_lost_leg_has_a_plan_and_the_diagonal_and_mid_pairs_too() -> None:
    walks = {lost for lost in LOST if shift_plan.tabulated(CENTRES, _keep(lost), RADIUS)[1]}
    assert {(i,) for i in range(6)} <= walks
    assert walks - {(i,) for i in range(6)} == {(0, 5), (1, 4), (2, 3)}


def test_the_packaged_description_s_plan_is_looked_up_not_searched() -> None:
    shift._GREEDY.clear()
    plan = shift.plan_for(CENTRES, _keep((5,)), RADIUS)
    assert plan is not None
    assert plan.how.startswith("lp ")
    assert not shift._GREEDY  # the greedy search did not run


def test_another_geometry_falls_back_to_the_greedy_search_which_stops_once_the_walk_repeats(
        ) -> None:
    wider = [(x * 1.1, y) for x, y in CENTRES]
    found, _ = shift_plan.tabulated(wider, _keep((1,)), RADIUS)
    assert not found
    plan = shift.plan_for(wider, _keep((1,)), RADIUS)
    assert isinstance(plan, ShiftPlan)
    assert plan.how == "greedy"
    assert len(plan.prefix) + len(plan.cycle) < 10 * 5  # stopped before ten cycles
    checked, reach = replay(plan, wider, RADIUS, cycles=3)
    assert checked.margin >= shift.MARGIN - 1e-9
    assert reach <= RADIUS + 2e-6
    assert shift.plan_for(wider, _keep((1,)), RADIUS) is plan  # cached


@pytest.mark.parametrize("lost", [(i,) for i in range(6)] + [(0, 5), (1, 4), (2, 3)])
def test_the_backward_plan_is_the_forward_one_turned_round_and_keeps_its_margin(
        lost: tuple[int, ...]) -> None:
    plan = shift.plan_for(CENTRES, _keep(lost), RADIUS, "backward")
    assert plan is not None
    assert plan.front  # starts from every foot at touch-down
    assert plan.heading == "backward"
    checked, reach = replay(plan, CENTRES, RADIUS, cycles=5)
    assert reach <= RADIUS + 2e-6
    assert checked.margin >= (MARGIN_ONE if len(lost) == 1 else MARGIN_TWO)
    assert checked.travel < -0.02  # m per cycle, backwards
    assert abs(shift_plan.drift(checked)) < 0.001


@pytest.mark.parametrize("heading", ["left", "right"])
@pytest.mark.parametrize("lost", [(i,) for i in range(6)] + [(0, 5), (1, 4), (2, 3)])
def test_the_sideways_plans_keep_their_margin_and_walk_straight_across(
        lost: tuple[int, ...], heading: str) -> None:
    plan = shift.plan_for(CENTRES, _keep(lost), RADIUS, heading)
    assert plan is not None
    assert plan.heading == heading
    checked, reach = replay(plan, CENTRES, RADIUS, cycles=5)
    assert reach <= RADIUS + 2e-6
    assert checked.margin >= (MARGIN_ONE if len(lost) == 1 else MARGIN_TWO)
    assert shift_plan.along(checked) > 0.02  # m per cycle
    assert abs(shift_plan.drift(checked)) < 0.001
