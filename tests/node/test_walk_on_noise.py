from hexotica.control import description
from hexotica.devices import BusFaults
from hexotica.node.batch_walk import RobotSim, WalkConfig, WalkResult
from hexotica.node.simulated import SIM_MARGIN
from hexotica.runtime import run_virtual

#: long enough for a few phases on the noisy line (at 3 s the walk was one step, and whether it
#: counted depended on where a retry's listening put the end of that phase)
SECONDS = 5.0


def _walk(give_up: float | None = None) -> WalkResult:
    cfg = WalkConfig(seconds=SECONDS, faults=BusFaults(garbage=500), give_up=give_up)
    return run_virtual(RobotSim(description.load(), cfg).run())


def test_the_simulated_walk_states_its_margin_and_give_up_silence() -> None:
    s = run_virtual(RobotSim(description.load(), WalkConfig(seconds=0.5)).run()).summary()
    assert s["reply_margin_ms"] == SIM_MARGIN * 1000 == 2.0
    assert s["give_up_s"] == description.load().give_up == 0.5


def test_a_walk_on_a_noisy_line_goes_on_where_the_old_give_up_rule_ended_it() -> None:
    old = _walk(give_up=0.0)
    assert old.failure is not None
    assert "did not answer" in old.failure
    new = _walk()
    assert new.failure is None
    assert new.summary()["unreachable"] == 0
    assert new.plant_distance() > 0.5 * _fault_free()
    # every slave's executions match what the master had acknowledged
    acked = {(a, q, m): n for (a, q, m), n in new.master.acknowledged.items()}
    executed = {(a, q, m): n for a, c in new.executions.items() for (q, m), n in c.items()}
    assert acked == executed


def _fault_free() -> float:
    cfg = WalkConfig(seconds=SECONDS)
    return run_virtual(RobotSim(description.load(), cfg).run()).plant_distance()


def test_a_slave_that_is_really_gone_ends_the_walk_within_the_window_naming_it() -> None:
    sim = RobotSim(description.load(), WalkConfig(seconds=10.0))
    gone_at = 2.0

    def cut(s: RobotSim) -> None:
        bus = None if s.robot is None or s.robot.sim is None else s.robot.sim.bus
        if s.elapsed >= gone_at and bus is not None and "slave2" in bus.drops:
            bus.silence("slave2")

    result = run_virtual(sim.run(cut))
    assert result.failure is not None
    assert result.failure.startswith("slave 2 leg ")
    assert "s of silence; marked unreachable" in result.failure
    # given up after the window of silence, which began at the first unanswered request
    # (the tripod may ask another slave's legs for up to a phase before it asks slave 2's)
    assert result.sim_seconds >= gone_at + 0.5
    assert result.sim_seconds <= gone_at + 0.1 + 0.5 + result.gait.nominal_phase
    # then every leg was told to stop (a broadcast: slave 2 cannot answer)
    assert result.master.broadcasts >= 1
