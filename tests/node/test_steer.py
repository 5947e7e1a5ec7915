"""Steering (issue 16) on virtual time against the simulated ground truth (``robot.sim.pose``):
a new twist reaches the body at the next gait tick, stop() stops it within 1.5 cm, and arcs and
turns inside the published envelope are followed within 15% in steady state."""

from __future__ import annotations

import functools
import math
from typing import Any

import pytest

import hexotica
from hexotica.control.steer import Limits
from hexotica.node.robot import Robot
from hexotica.node.telemetry import Pose
from hexotica.runtime import run_virtual

#: each gait's own default speed (m/s) for the walk before a change
WALK = {"tripod": 0.05, "ripple": 0.025, "wave": 0.015}


def _run(gait: str, body: Any) -> Any:
    async def main() -> Any:
        async with hexotica.simulated_robot(seed=0) as robot:
            if gait != "tripod":
                await robot.change_gait(gait)
            return await body(robot)

    return run_virtual(main())


def _along(a: Pose, b: Pose, heading: float) -> tuple[float, float]:
    """The displacement a -> b along and across ``heading`` (start frame), m."""
    dx, dy = b.x - a.x, b.y - a.y
    c, s = math.cos(heading), math.sin(heading)
    return dx * c + dy * s, -dx * s + dy * c


#: at 5.37 s the tripod's stance feet have just touched down at the front of their stroke
#: circles, where each one's new line leaves its circle within a few mm: the swinging tripod is
#: hurried down to take the stance over (control/steer.py, "A stuck foot")
CASES = [(at, change, gait) for at in (5.0, 5.37, 5.71)
         for change in ("sideways", "turn", "backwards") for gait in ("tripod", "ripple", "wave")]

NEW = {"sideways": (0.0, 0.6, 0.0), "turn": (0.0, 0.0, 2.5), "backwards": (-1.0, 0.0, 0.0)}


@functools.cache
def _change(at: float, change: str, gait: str) -> tuple[float, float, float, int]:
    """After ``at`` s of walking forward, the change to ``change``, watched for 1 s: the most
    travel in the old direction, the travel (or turn) in the new one, and the WARNING errors
    the legs reported over the whole run."""
    v = WALK[gait]
    new = tuple(k * v for k in NEW[change])

    async def body(robot: Robot) -> tuple[float, float, float, int]:
        await robot.drive(v, 0.0, 0.0)
        await robot.wait(seconds=at)
        assert robot.sim is not None
        p0 = robot.sim.pose
        await robot.drive(*new)
        worst = 0.0  # the most travel in the old direction (forward) after the change
        for _ in range(50):
            await robot.wait(seconds=0.02)
            fwd, _ = _along(p0, robot.sim.pose, p0.heading)
            worst = max(worst, fwd)
        p1 = robot.sim.pose
        fwd, side = _along(p0, p1, p0.heading)
        moved = body_turn(p0, p1) if change == "turn" else side if change == "sideways" else -fwd
        return worst, moved, math.hypot(*new[:2]) or new[2], robot.warnings_heard

    return _run(gait, body)  # type: ignore[no-any-return]


@pytest.mark.parametrize(("at", "change", "gait"), CASES)
def test_a_new_twist_reaches_the_body_at_the_next_tick(at: float, change: str, gait: str) -> None:
    worst, moved, want, _ = _change(at, change, gait)
    assert worst <= 0.01, f"went on {worst * 100:.2f} cm in the old direction"
    assert moved >= 0.5 * want, f"moved {moved:.4f} (m or rad) in 1 s of {want} per s"


#: a change as the swinging tripod comes down (its stance starts at about 5.30 s)
LANDING = (5.12, 5.15, 5.18, 5.21, 5.24, 5.27, 5.30)


@pytest.mark.parametrize("change", list(NEW))
@pytest.mark.parametrize("at", LANDING)
def test_a_foot_about_to_land_is_not_swept_along_the_ground(at: float, change: str) -> None:
    worst, _, _, warnings = _change(at, change, "tripod")
    assert worst <= 0.01, f"went on {worst * 100:.2f} cm in the old direction"
    # a hurried swing is no faster than its joints follow (no ERR_MTR_SPD_LTD)
    assert warnings == 0


@pytest.mark.parametrize("change", list(NEW))
@pytest.mark.parametrize("at", LANDING)
def test_a_change_as_the_swinging_tripod_lands_reaches_the_body_within_a_second(
        at: float, change: str) -> None:
    # in the last 0.1 s before it lands (5.21-5.30 s), the tripod nearly down goes back up only
    # part way and comes straight down to a shorter first chord near where it was going; the
    # stance feet take a change to backwards even if their slave already reported them in
    # position, and the legs about to lift come straight back down where they stand
    _, moved, want, _ = _change(at, change, "tripod")
    assert moved >= 0.5 * want, f"moved {moved:.4f} (m or rad) in 1 s of {want} per s"


def body_turn(a: Pose, b: Pose) -> float:
    return (b.heading - a.heading + math.pi) % (2 * math.pi) - math.pi


@pytest.mark.parametrize("gait", ["tripod", "ripple", "wave"])
@pytest.mark.parametrize("at", [0.0, 0.2, 0.45, 0.7, 0.95])
def test_stop_at_any_moment_of_a_phase_stops_the_body_within_a_centimetre_and_a_half(
        gait: str, at: float) -> None:
    async def body(robot: Robot) -> tuple[float, tuple[bool, ...], bool]:
        await robot.drive(WALK[gait], 0.0, 0.0)
        await robot.wait(seconds=6.0)
        # a point of the phase: a share of the gait's nominal phase after its start
        steps = robot.steps
        await robot.wait(steps=1)
        assert robot.steps == steps + 1
        await robot.wait(seconds=at * robot.gait_object.nominal_phase)
        assert robot.sim is not None
        p0 = robot.sim.pose
        await robot.stop()
        p_stop = robot.sim.pose
        ground = robot.sim.truth().on_ground
        await robot.wait(seconds=1.0)
        p1 = robot.sim.pose
        return max(math.dist((p0.x, p0.y), (p.x, p.y)) for p in (p_stop, p1)), ground, \
            robot.walking

    travel, ground, walking = _run(gait, body)
    assert travel <= 0.015, f"the body went on {travel * 100:.2f} cm after stop()"
    assert all(ground), ground
    assert not walking


def _steady(gait: str, twist: tuple[float, float, float]) -> tuple[float, float, float]:
    """The body twist measured over 8 s after 5 s of ``twist`` (body frame, arc-corrected)."""

    async def body(robot: Robot) -> tuple[float, float, float]:
        await robot.drive(*twist)
        await robot.wait(seconds=5.0)
        assert robot.sim is not None
        a = robot.sim.pose
        turned, prev = 0.0, a.heading
        span = 8.0
        for _ in range(32):
            await robot.wait(seconds=span / 32)
            h = robot.sim.pose.heading
            turned += (h - prev + math.pi) % (2 * math.pi) - math.pi
            prev = h
        b = robot.sim.pose
        mid = a.heading + turned / 2
        fwd, side = _along(a, b, mid)
        if abs(math.sin(turned / 2)) > 1e-3:
            k = (turned / 2) / math.sin(turned / 2)
            fwd, side = fwd * k, side * k
        return fwd / span, side / span, turned / span

    return _run(gait, body)  # type: ignore[no-any-return]


def _grid(lim: Limits) -> list[tuple[float, float, float]]:
    """Twists across the envelope: the corners, turning in place both ways, three arcs."""
    f = 0.95
    return [(f * lim.vx, 0.0, 0.0), (-f * lim.vx, 0.0, 0.0), (0.0, f * lim.vy, 0.0),
            (0.0, 0.0, f * lim.wz), (0.0, 0.0, -0.5 * lim.wz),
            (0.5 * lim.vx, 0.0, 0.45 * lim.wz), (-0.4 * lim.vx, 0.3 * lim.vy, -0.3 * lim.wz),
            # a tight arc: about a point just outside the clearance beyond the left legs
            (0.4 * lim.vx, 0.0, 0.4 * lim.vx / (0.16 + 1.1 * lim.pivot_clearance))]


@pytest.mark.parametrize("case", range(8))
@pytest.mark.parametrize("gait", ["tripod", "ripple", "wave"])
def test_arcs_and_turns_inside_the_envelope_are_followed_within_15_percent(
        gait: str, case: int) -> None:
    async def limits(robot: Robot) -> Limits:
        return robot.limits

    twist = _grid(_run(gait, limits))[case]
    got = _steady(gait, twist)
    # each component within 15% of the command; a component commanded zero within 15% of the
    # command's size (a turn rate counted at 0.2 m from the centre, about a foot's radius)
    size = max(abs(twist[0]), abs(twist[1]), 0.2 * abs(twist[2]))
    for want, have, name, k in zip(twist, got, ("vx", "vy", "wz"), (1.0, 1.0, 0.2),
                                   strict=True):
        tol = 0.15 * (abs(want) if want != 0 else size / k)
        assert abs(have - want) <= tol, f"{name}: {have:.4f} for {want:.4f} (measured {got})"


def test_drive_outside_the_envelope_raises_naming_the_limit() -> None:
    async def body(robot: Robot) -> None:
        lim = robot.limits
        with pytest.raises(ValueError, match=r"Robot\.limits\.wz"):
            await robot.drive(0.0, 0.0, 1.1 * lim.wz)
        with pytest.raises(ValueError, match=r"Robot\.limits\.foot_speed"):
            await robot.drive(0.9 * lim.vx, 0.0, 0.9 * lim.wz)
        with pytest.raises(ValueError, match=r"pivot_clearance = 0.038 m of MID LEFT"):
            await robot.drive(0.02, 0.0, 0.02 / 0.17)  # about a point 1 cm beyond its centre
        assert not robot.walking

    _run("tripod", body)


def test_the_strokes_of_one_phase_end_together_a_slow_leg_takes_a_shorter_stroke() -> None:
    async def body(robot: Robot) -> list[float]:
        await robot.drive(0.03, 0.0, 0.15)  # an arc: the inner legs push slower
        await robot.wait(seconds=8.0)
        log = robot.gait_object.log
        # every stance stroke after the first 3 s: (started, ended), by leg
        pairs: list[tuple[float, float]] = []
        start: dict[int, float] = {}
        for ev in log.events:
            if ev.t - robot.t0 < 3.0:
                continue
            if ev.kind == "move" and ev.via == 1 and ev.leg not in start:
                start[ev.leg] = ev.t
            elif ev.kind == "reached" and ev.via == 1 and ev.leg in start:
                pairs.append((start.pop(ev.leg), ev.t))
            elif ev.kind == "move" and ev.via != 1:
                start.pop(ev.leg, None)
        # a tripod's three strokes start within a few ms of each other
        pairs.sort()
        groups: list[list[tuple[float, float]]] = []
        for p in pairs:
            if groups and p[0] - groups[-1][0][0] < 0.05:
                groups[-1].append(p)
            else:
                groups.append([p])
        return [max(e for _, e in g) - min(e for _, e in g) for g in groups if len(g) == 3]

    spreads = _run("tripod", body)
    assert len(spreads) >= 4
    assert max(spreads) <= 0.1, spreads
