import random

import pytest

from hexotica.devices import SimJoint, seeds
from hexotica.node.simulated import build_simulated_robot
from hexotica.runtime import run_virtual


def _head(rng: random.Random, n: int = 8) -> tuple[float, ...]:
    copy = random.Random()
    copy.setstate(rng.getstate())  # look, do not draw
    return tuple(copy.random() for _ in range(n))


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_no_two_random_streams_of_the_simulated_robot_are_equal(seed: int) -> None:
    async def main() -> None:
        bot = build_simulated_robot(seed=seed)
        assert bot.sim is not None
        streams = {"bus": bot.sim.bus.rng}
        for name, leg in zip(bot.names, bot.sim.joints, strict=True):
            for j, joint in enumerate(leg):
                assert isinstance(joint, SimJoint)
                streams[f"{name} joint {j}"] = joint._rng
        assert len(streams) == 1 + 18
        heads = {name: _head(rng) for name, rng in streams.items()}
        assert len(set(heads.values())) == len(heads), "two streams draw the same numbers"
        bot.sim.bus.close()

    run_virtual(main())


def test_the_derivation_separates_every_place_and_kind() -> None:
    keys = [(seed, kind, slave, leg, joint) for seed in (0, 1, 1000) for kind in sorted(seeds.KINDS)
            for slave in range(7) for leg in range(6) for joint in range(3)]
    derived = {seeds.derive(*k) for k in keys}
    assert len(derived) == len(keys)
    # the old sum, seed * 1000 + leg * 10 + joint, gave (1, leg 0) what (0, leg 100) had
    assert seeds.derive(1, "pot", 1, 0, 0) != seeds.derive(0, "pot", 1, 100, 0)


def test_a_derived_stream_replays_and_an_unknown_kind_is_refused() -> None:
    assert _head(seeds.stream(3, "pot", 2, 1, 0)) == _head(seeds.stream(3, "pot", 2, 1, 0))
    # pinned: a run's seed must replay on every platform and Python (hashlib, not hash())
    assert seeds.derive(0, "bus") == 0x8EBC13E228048599
    assert seeds.derive(5, "pot", 2, 1, 0) == 0x900C67A065C7EE2A
    with pytest.raises(ValueError, match="unknown random stream"):
        seeds.derive(0, "pots")
