import pytest

from hexotica.control import description
from hexotica.devices import MemoryStream, SimBus
from hexotica.node.bus_master import DEFAULT_MARGIN, DEFAULT_RETRIES, BusPolicy
from hexotica.proto.wire import LineTiming
from hexotica.runtime import run_virtual
from tests.control.test_description import packaged


def test_the_policy_comes_from_the_description() -> None:
    desc = description.load()
    p = BusPolicy.from_description(desc)
    assert p.timing == LineTiming(desc.baud, desc.turnaround_s(desc.baud))
    assert (p.margin, p.retries, p.give_up) == (DEFAULT_MARGIN, DEFAULT_RETRIES, desc.give_up)


def test_each_override_replaces_one_value_and_the_turnaround_follows_the_baud() -> None:
    doc = packaged()
    doc["bus"]["give_up"] = 2.0
    desc = description.parse(doc)
    p = BusPolicy.from_description(desc, baud=9600, margin=0.001, retries=1, give_up=0.0)
    assert p.timing == LineTiming(9600, desc.turnaround_s(9600))
    assert p.timing.turnaround == pytest.approx(3.5 * 10 / 9600)
    assert (p.margin, p.retries, p.give_up) == (0.001, 1, 0.0)
    assert BusPolicy.from_description(desc).give_up == 2.0
    doc["bus"]["turnaround"] = 0.025  # a turnaround the file sets wins at any baud
    assert BusPolicy.from_description(description.parse(doc), baud=9600).timing.turnaround \
        == 0.025


@pytest.mark.parametrize("kw", [{"retries": -1}, {"margin": float("nan")},
                                {"give_up": float("inf")}, {"margin": -1.0}])
def test_a_policy_refuses_a_negative_or_non_finite_value(kw: dict[str, float]) -> None:
    with pytest.raises(ValueError, match="must"):
        BusPolicy.from_description(description.load(), **kw)  # type: ignore[arg-type]


def test_a_master_built_from_a_policy_runs_that_policy() -> None:
    p = BusPolicy.from_description(description.load(), margin=0.004, retries=2, give_up=0.1)
    m = p.master(MemoryStream("m"), seq_start=5)
    assert m.policy == p
    assert (m.margin, m.retries, m.give_up, m.turnaround) == (0.004, 2, 0.1, p.timing.turnaround)


def test_the_simulated_robot_s_master_runs_the_description_s_policy() -> None:
    from hexotica.node.simulated import build_simulated_robot, sim_margin

    async def main() -> None:
        bot = build_simulated_robot(give_up=0.25)
        desc = description.load()
        assert bot.master.policy == BusPolicy.from_description(desc, margin=sim_margin(),
                                                               give_up=0.25)
        assert bot.sim is not None
        assert isinstance(bot.sim.bus, SimBus)
        bot.sim.bus.close()

    run_virtual(main())
