"""The Robot's mode machine: the table is total, no call wedges (before the first tick, twice
at once, after close), the first error is the one reported, and random call sequences from
several tasks keep the invariants (h2's style: a RuleBasedStateMachine on virtual time)."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, Coroutine
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

import hexotica
from hexotica.control.body import Twist
from hexotica.control.gait import LIFT_OFF, TOUCH_DOWN
from hexotica.node.modes import (
    BUSY,
    MOVING,
    REFUSED,
    TABLE,
    Event,
    Mode,
    PoseOverridden,
    RobotBusy,
    RobotClosed,
    RobotFailed,
    StopOverridden,
)
from hexotica.node.robot import Robot
from hexotica.runtime import VirtualEventLoop, run_virtual

#: the longest any call may take, virtual seconds: a stop drains at most a phase (the slowest
#: gait's phase timeout is what bounds it), a command returns at once
STOP_BOUND = 30.0
AT_ONCE = 1.0
GAITS = ("tripod", "ripple", "wave")
#: what a call may raise in the course of things
OUTCOMES = (ValueError, RobotFailed, RobotClosed, StopOverridden, RobotBusy, PoseOverridden)


def on_robot(body: Callable[[Robot], Awaitable[None]]) -> None:
    async def main() -> None:
        async with hexotica.simulated_robot() as robot:
            await body(robot)

    run_virtual(main())


async def bounded(call: Awaitable[object], bound: float = STOP_BOUND) -> float:
    """Await ``call`` within ``bound`` virtual seconds; the virtual seconds it took."""
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    async with asyncio.timeout(bound):
        await call
    return loop.time() - t0


def feet_down(robot: Robot) -> bool:
    """Every leg in service stands at touch-down or lift-off (or was never moved), as the master
    knows it and as the simulated feet show it."""
    assert robot.sim is not None
    truth = robot.sim.truth()
    for t, down in zip(robot.gait_object.tracks, truth.on_ground, strict=True):
        if not t.enabled or t.via is None:
            continue
        if not (t.reached and t.via in (TOUCH_DOWN, LIFT_OFF) and down):
            return False
    return True


def test_the_table_defines_every_mode_and_event() -> None:
    assert set(TABLE) == {(m, e) for m in Mode for e in Event}
    for (mode, event), nxt in TABLE.items():
        if mode in (Mode.FAILING, Mode.FAILED, Mode.CLOSED) and event in (
                Event.WALK, Event.STOP, Event.CHANGE_GAIT, Event.TAKE_OUT, Event.POSE):
            assert nxt is REFUSED
        elif nxt is BUSY:  # a pose only standing; while posing no walk, no leg taken out
            assert (event is Event.POSE and mode in MOVING) or (
                mode is Mode.POSING and event in (Event.WALK, Event.TAKE_OUT))
        else:
            assert isinstance(nxt, Mode)


@pytest.mark.parametrize("second", ["stop", "change_gait", "walk_other", "disable_leg",
                                    "drive_zero"])
def test_no_call_right_after_walk_wedges_the_robot_before_its_first_tick(second: str) -> None:
    async def body(robot: Robot) -> None:
        await robot.walk("tripod")
        calls: dict[str, Callable[[], Coroutine[Any, Any, None]]] = {
            "stop": robot.stop,
            "change_gait": lambda: robot.change_gait("ripple"),
            "walk_other": lambda: robot.walk("wave"),
            "disable_leg": lambda: robot.disable_leg("MID LEFT"),
            "drive_zero": lambda: robot.drive(0, 0, 0),
        }
        await bounded(calls[second]())
        await bounded(robot.stop())
        assert robot.mode is Mode.STANDING
        assert not robot.walking
        assert feet_down(robot)
        await robot.walk("wave")
        await bounded(robot.wait(steps=2))
        assert robot.steps >= 2

    on_robot(body)


def test_any_number_of_stops_at_once_all_return_standing() -> None:
    async def body(robot: Robot) -> None:
        await robot.walk("tripod")
        await robot.wait(steps=3)
        took = await bounded(asyncio.gather(*(robot.stop() for _ in range(4))))
        assert took > 0  # they waited for the drain
        assert robot.mode is Mode.STANDING
        assert feet_down(robot)
        await bounded(robot.stop(), AT_ONCE)  # standing: at once

    on_robot(body)


def test_a_walk_that_overrides_a_stop_releases_its_waiters_with_stop_overridden() -> None:
    async def body(robot: Robot) -> None:
        await robot.walk("tripod")
        await robot.wait(steps=3)
        stops = [asyncio.ensure_future(robot.stop()) for _ in range(2)]
        await asyncio.sleep(0.03)
        assert robot.mode is Mode.STOPPING
        await robot.drive(0.03, 0, 0)
        for s in stops:
            with pytest.raises(StopOverridden):
                await bounded(s, AT_ONCE)
        assert robot.walking
        steps = robot.steps
        await bounded(robot.wait(steps=2))
        assert robot.steps >= steps + 2
        assert robot.gait == "tripod"

    on_robot(body)


def test_a_gait_change_during_a_stop_is_kept_for_the_next_walk() -> None:
    async def body(robot: Robot) -> None:
        await robot.walk("tripod")
        await robot.wait(steps=3)
        stopping = asyncio.ensure_future(robot.stop())
        await asyncio.sleep(0.03)
        await robot.change_gait("ripple")
        await bounded(stopping)
        assert robot.mode is Mode.STANDING
        assert robot.gait == "ripple"
        await robot.drive(0.02, 0, 0)
        assert robot.gait == "ripple"

    on_robot(body)


def test_a_cancelled_stop_leaves_the_other_waiters_waiting() -> None:
    async def body(robot: Robot) -> None:
        await robot.walk("tripod")
        await robot.wait(steps=3)
        first = asyncio.ensure_future(robot.stop())
        second = asyncio.ensure_future(robot.stop())
        await asyncio.sleep(0.03)
        first.cancel()
        await bounded(second)
        assert first.cancelled()
        assert robot.mode is Mode.STANDING

    on_robot(body)


def test_after_the_block_every_call_raises_robot_closed_at_once() -> None:
    async def main() -> Robot:
        async with hexotica.simulated_robot() as robot:
            await robot.walk("tripod")
            await robot.wait(steps=2)
        assert not robot.walking
        assert robot.mode is Mode.CLOSED
        calls: list[Awaitable[None]] = [
            robot.walk(), robot.drive(0.02, 0, 0), robot.drive(0, 0, 0), robot.stop(),
            robot.change_gait("ripple"), robot.disable_leg("MID LEFT"),
            robot.wait(seconds=1), robot.wait(steps=1)]
        for call in calls:
            with pytest.raises(RobotClosed):
                await bounded(call, AT_ONCE)
        return robot

    robot = run_virtual(main())
    assert isinstance(robot, Robot)


def test_a_stop_waiting_when_the_block_exits_raises_robot_closed() -> None:
    async def main() -> None:
        waiter: asyncio.Future[None] | None = None
        async with hexotica.simulated_robot() as robot:
            await robot.walk("tripod")
            await robot.wait(steps=3)
            waiter = asyncio.ensure_future(robot.stop())
            await asyncio.sleep(0.03)
        with pytest.raises(RobotClosed):
            await bounded(waiter, AT_ONCE)

    run_virtual(main())


def test_the_first_error_is_the_one_reported_when_a_second_leg_is_lost() -> None:
    async def body(robot: Robot) -> None:
        await robot.walk("tripod")
        await robot.wait(steps=3)
        await robot.disable_leg("MID LEFT")
        await robot.wait(steps=4)
        with pytest.raises(RobotFailed):  # MID LEFT and FRONT LEFT: no walk is left (the two
            await robot.disable_leg("FRONT LEFT")  # mid legs walk on: tests/node/test_shift_pairs)
        assert robot.mode is Mode.FAILED
        assert "no statically stable gait is left without" in robot.failure_text
        await asyncio.sleep(1.0)  # the brake's abort of the request in flight comes later
        assert "no statically stable gait is left without" in robot.failure_text
        with pytest.raises(RobotFailed, match="no statically stable gait"):
            await bounded(robot.wait(seconds=1), AT_ONCE)
        with pytest.raises(RobotFailed):
            await bounded(robot.stop(), AT_ONCE)

    on_robot(body)


@pytest.mark.parametrize("at", [3.0, 3.15, 3.3, 3.45])
def test_a_pair_of_lost_legs_that_leaves_no_gait_fails_the_robot_standing(at: float) -> None:
    """Both front legs lost (no gait walks on without them): every other foot is down and braked
    before disable_leg raises (the tripod mid-stride: before, the failure braked at once, up
    to three feet in the air)."""
    async def body(robot: Robot) -> None:
        await robot.walk("tripod")
        await robot.wait(seconds=at)
        await robot.disable_leg("FRONT RIGHT")
        with pytest.raises(RobotFailed) as info:
            await bounded(robot.disable_leg("FRONT LEFT"), 10.0)
        assert robot.mode is Mode.FAILED
        text = str(info.value)
        assert "no statically stable gait is left without FRONT RIGHT, FRONT LEFT" in text
        assert text.endswith("stopped standing, every other foot down"), text
        assert robot.failure_text in text
        assert feet_down(robot)
        assert robot.sim is not None
        lost = {robot.names.index("FRONT RIGHT"), robot.names.index("FRONT LEFT")}
        on = robot.sim.truth().on_ground
        assert all(on[i] for i in range(len(on)) if i not in lost), on
        with pytest.raises(RobotFailed, match="stopped standing"):
            await bounded(robot.walk("wave"), AT_ONCE)

    on_robot(body)


def test_a_failing_robot_refuses_calls_and_a_waiting_stop_learns_it_failed() -> None:
    async def body(robot: Robot) -> None:
        await robot.walk("tripod")
        await robot.wait(seconds=3.2)
        stopping = asyncio.ensure_future(robot.stop())
        await asyncio.sleep(0)
        await robot.disable_leg("FRONT RIGHT")
        lost = asyncio.ensure_future(robot.disable_leg("FRONT LEFT"))
        await asyncio.sleep(0)
        assert robot.mode is Mode.FAILING
        assert robot.walking
        with pytest.raises(RobotFailed, match="stopping, the feet to the ground first"):
            await robot.change_gait("ripple")
        for waiter in (stopping, lost):
            with pytest.raises(RobotFailed, match="stopped standing"):
                await bounded(waiter, 10.0)
        assert not robot.walking

    on_robot(body)


def test_a_wait_for_steps_returns_when_the_robot_stands() -> None:
    async def body(robot: Robot) -> None:
        await bounded(robot.wait(steps=5), AT_ONCE)  # standing: no step will come
        await robot.walk("tripod")
        waiting = asyncio.ensure_future(robot.wait(steps=10_000))
        await robot.wait(steps=2)
        await robot.stop()
        await bounded(waiting, AT_ONCE)

    on_robot(body)


# -- random sequences ------------------------------------------------------------------------

#: inside every gait's envelope (Robot.limits), but the last: refused (ValueError) in the wave
TWISTS = st.sampled_from([Twist(), Twist(0.012, 0, 0), Twist(0, 0.01, 0), Twist(0, 0, 0.05),
                          Twist(-0.008, 0.004, 0.03), Twist(0.03, 0, 0)])
LEGS = st.sampled_from(["FRONT LEFT", "MID LEFT", "REAR RIGHT", "MID RIGHT"])
CALLS = st.sampled_from(["walk", "drive", "stop", "change_gait", "disable_leg", "pose_body"])
#: poses of the body (x, yaw), inside the reach
POSES = st.sampled_from([(0.0, 0.0), (0.01, 0.0), (-0.012, 0.04)])


class RobotModes(RuleBasedStateMachine):
    """Calls from several tasks at once, on one virtual loop kept across the rules."""

    def __init__(self) -> None:
        super().__init__()
        self.runner = asyncio.Runner(loop_factory=VirtualEventLoop)
        self.cm = hexotica.simulated_robot()
        self.robot = self.runner.run(self.cm.__aenter__())
        self.closed = False
        #: what was asked last: the gait selected, whether the robot should move
        self.gait = "tripod"
        self.moving = False
        #: stop() calls under way: (task, virtual time started)
        self.stops: list[tuple[asyncio.Task[None], float]] = []

    @property
    def loop(self) -> asyncio.AbstractEventLoop:
        return self.runner.get_loop()

    def run(self, coro: Coroutine[Any, Any, object]) -> object:
        return self.runner.run(coro)

    def call(self, name: str, arg: object) -> Coroutine[Any, Any, None]:
        r = self.robot
        if name == "walk":
            assert isinstance(arg, str)
            return r.walk(arg)
        if name == "drive":
            assert isinstance(arg, Twist)
            return r.drive(arg.vx, arg.vy, arg.wz)
        if name == "stop":
            return r.stop()
        if name == "change_gait":
            assert isinstance(arg, str)
            return r.change_gait(arg)
        if name == "pose_body":
            assert isinstance(arg, tuple)
            return r.pose_body(x=arg[0], yaw=arg[1])
        assert isinstance(arg, str)
        return r.disable_leg(arg)

    def expect(self, name: str, arg: object, outcome: BaseException | None) -> None:
        """Update the model with what a call did, and check its outcome was one it may have."""
        if self.closed:
            assert isinstance(outcome, RobotClosed), outcome
            return
        if self.robot.mode is Mode.FAILED:
            # refused on its arguments, or overridden, before the robot failed (two calls at
            # once), or refused after
            assert outcome is None or isinstance(outcome, OUTCOMES), outcome
            return
        if outcome is not None:
            assert isinstance(outcome, ValueError | StopOverridden | RobotFailed | RobotBusy
                              | PoseOverridden), outcome
            assert not isinstance(outcome, RobotBusy) or name in (
                "pose_body", "walk", "drive", "disable_leg"), outcome
            return
        if name == "pose_body":  # it returned: the body is there, the robot stands
            assert self.robot.mode is Mode.STANDING or not self.moving
            self.moving = False
            return
        if name == "walk":
            assert isinstance(arg, str)
            self.gait, self.moving = arg, True
        elif name == "drive":
            assert isinstance(arg, Twist)
            self.moving = not arg.is_zero
        elif name == "stop":
            self.moving = False
        elif name == "change_gait":
            assert isinstance(arg, str)
            self.gait = arg
        elif self.robot.legs_lost:
            self.gait = "wave"

    def arg_for(self, name: str, data: st.DataObject) -> object:
        if name in ("walk", "change_gait"):
            return data.draw(st.sampled_from(GAITS))
        if name == "drive":
            return data.draw(TWISTS)
        if name == "disable_leg":
            return data.draw(LEGS)
        if name == "pose_body":
            return data.draw(POSES)
        return None

    @rule(name=CALLS, data=st.data())
    def one_call(self, name: str, data: st.DataObject) -> None:
        arg = self.arg_for(name, data)
        bound = STOP_BOUND if name in ("stop", "drive", "pose_body") else AT_ONCE
        outcome: BaseException | None = None
        try:
            self.run(bounded(self.call(name, arg), bound))
        except OUTCOMES as exc:
            outcome = exc
        self.expect(name, arg, outcome)

    @rule(first=CALLS, second=CALLS, data=st.data())
    def two_calls_at_once(self, first: str, second: str, data: st.DataObject) -> None:
        args = [self.arg_for(first, data), self.arg_for(second, data)]

        async def both() -> list[BaseException | None]:
            tasks = [asyncio.ensure_future(self.call(n, a))
                     for n, a in zip((first, second), args, strict=True)]
            _done, pending = await asyncio.wait(tasks, timeout=STOP_BOUND)
            assert not pending, "a call did not return within the bound"
            return [t.exception() for t in tasks]

        outcomes = self.run(both())
        assert isinstance(outcomes, list)
        for name, arg, outcome in zip((first, second), args, outcomes, strict=True):
            if isinstance(outcome, StopOverridden):
                continue  # the other call walked on: the model follows that one
            self.expect(name, arg, outcome)
        if StopOverridden in {type(o) for o in outcomes}:
            self.moving = True

    @rule()
    def stop_in_the_background(self) -> None:
        task = self.loop.create_task(self.robot.stop())
        self.stops.append((task, self.loop.time()))
        self.run(asyncio.sleep(0))  # the call is made: the robot is stopping
        if not self.closed and self.robot.mode is not Mode.FAILED:
            self.moving = False

    @precondition(lambda self: any(not t.done() for t, _ in self.stops))
    @rule()
    def cancel_a_waiting_stop(self) -> None:
        task = next(t for t, _ in self.stops if not t.done())
        task.cancel()

    @rule(seconds=st.sampled_from([0.0, 0.02, 0.3, 1.5]))
    def wait(self, seconds: float) -> None:
        self.run(asyncio.sleep(seconds))

    @precondition(lambda self: not self.closed)
    @rule()
    def leave_the_block(self) -> None:
        self.run(self.cm.__aexit__(None, None, None))
        self.closed = True

    @invariant()
    def every_stop_returns_within_its_bound(self) -> None:
        now = self.loop.time()
        for task, started in self.stops:
            assert task.done() or now - started <= STOP_BOUND, "a stop() is wedged"
        finished = [(t, s) for t, s in self.stops if t.done()]
        for task, _ in finished:
            if not task.cancelled() and task.exception() is not None:
                assert isinstance(task.exception(), StopOverridden | RobotFailed | RobotClosed)
        self.stops = [(t, s) for t, s in self.stops if not t.done()]

    @invariant()
    def the_mode_agrees_with_what_was_asked(self) -> None:
        r = self.robot
        assert r.walking == (r.mode in MOVING)
        if self.closed:
            assert r.mode is Mode.CLOSED
            assert not r.walking
            return
        if r.mode is Mode.FAILED:
            assert r.failure is not None
            assert r.failure_text
            return
        assert r.selected_gait == self.gait
        if r.mode is Mode.WALKING:
            assert self.moving
            assert r.gait.split(" ")[0] == self.gait
        if r.mode is Mode.STANDING:
            assert feet_down(r)
        if not self.moving:
            assert r.mode in (Mode.STANDING, Mode.STOPPING, Mode.POSING)
            assert r.command == Twist()

    def teardown(self) -> None:
        try:
            if not self.closed:
                self.run(self.cm.__aexit__(None, None, None))
            for task, _ in self.stops:
                task.cancel()
        finally:
            self.runner.close()


RobotModes.TestCase.settings = settings(max_examples=100, stateful_step_count=25,
                                        deadline=None)
test_random_call_sequences_keep_the_robot_total = RobotModes.TestCase


def test_docs_robot_md_shows_the_table_of_the_code() -> None:
    text = (Path(__file__).parents[2] / "docs" / "robot.md").read_text()
    for mode in Mode:
        nexts = [TABLE[(mode, e)] for e in Event]
        cells = [n.value if isinstance(n, Mode) else "busy" if n is BUSY else "refused"
                 for n in nexts]
        assert f"| {mode.value} | " + " | ".join(cells) + " |" in text
