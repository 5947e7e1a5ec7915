"""What the Robot reports of itself: snapshots, each leg's state, the bus figures.

A :class:`Reporter` reads the parts it is given (the gait driver, the bus master's statistics,
the gait task's statistics, the odometry and, in a simulation, a ground-truth callback) and
never changes them. Two figures are percentiles over thousands of samples, the dearest part of
a snapshot; each is recomputed only every so often (:data:`RTT_EVERY` new replies,
:data:`LATENESS_EVERY` ticks), and at every new tick while there are few.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from hexotica.control import body
from hexotica.control.body import Pose
from hexotica.control.description import RobotDescription
from hexotica.control.gait import LegTrack
from hexotica.control.leg_info import LegInfo
from hexotica.node.bus_master import MasterStats
from hexotica.node.driver import GaitDriver
from hexotica.node.telemetry import BusFigures, LegPhase, LegSnapshot, SimTruth, Snapshot
from hexotica.proto import ErrorRecord, Severity
from hexotica.runtime.stats import TaskStats

#: new replies between two computations of the round-trip percentiles in a snapshot
RTT_EVERY = 50
#: gait ticks between two computations of the gait handler's lateness p99 in a snapshot
LATENESS_EVERY = 50


class Reporter:
    """The snapshots of one robot (see the module docstring)."""

    def __init__(self, desc: RobotDescription, driver: GaitDriver, *,
                 master: Callable[[], MasterStats], task: Callable[[], TaskStats],
                 odometry: Callable[[], Pose], now: Callable[[], float],
                 truth: Callable[[], SimTruth] | None = None) -> None:
        self.desc = desc
        self.driver = driver
        self.hips = tuple(body.hip(desc, i) for i in driver.ids)
        self._master = master
        self._task = task
        self._odometry = odometry
        self._now = now
        self._truth = truth
        self._rtt_cache: tuple[int, float | None, float | None] | None = None
        self._late_cache: tuple[int, float] | None = None

    def bus(self) -> BusFigures:
        st = self._master()
        if self._rtt_cache is None or st.replies - self._rtt_cache[0] >= RTT_EVERY:
            self._rtt_cache = (st.replies, ms(st.rtt(50)), ms(st.rtt(99)))
        _, p50, p99 = self._rtt_cache
        return BusFigures(st.requests, st.replies, st.retries, st.timeouts, st.naks,
                          st.unreachable, st.broadcasts, p50, p99)

    def legs(self) -> tuple[LegSnapshot, ...]:
        return tuple(_leg_snapshot(t, leg) for t, leg in zip(self.driver.gait.tracks,
                                                              self.driver.legs, strict=True))

    def snapshot(self) -> Snapshot:
        d = self.driver
        tracks = d.gait.tracks
        feet = tuple(
            body.via_point(self.desc, ident, t.via if t.via is not None else 0, t.alpha_sent)
            for t, ident in zip(tracks, d.ids, strict=True))
        st = self._task()
        cached = self._late_cache
        if cached is None or (st.ticks != cached[0] and (
                st.ticks - cached[0] >= LATENESS_EVERY or st.ticks <= LATENESS_EVERY)):
            self._late_cache = cached = (st.ticks, st.lateness_p99)
        return Snapshot(
            t=self._now(), gait=d.gait.name, walking=d.moving, command=d.command,
            speed=d.speed, steps=d.steps, cycles=d.cycles, pose=self._odometry(),
            legs=self.legs(), hips=self.hips, feet_commanded=feet, bus=self.bus(),
            lateness_p99_ms=ms(cached[1]),
            sim=self._truth() if self._truth is not None else None,
            body_pose=d.body_pose(),
        )


def ms(seconds: float) -> float | None:
    """Seconds as milliseconds, rounded for reports; None for NaN (no sample)."""
    return None if math.isnan(seconds) else round(seconds * 1000.0, 4)


def _leg_snapshot(t: LegTrack, leg: LegInfo) -> LegSnapshot:
    if not t.enabled:
        phase = LegPhase.LIFTED
    elif t.reported is None:
        phase = LegPhase.IDLE
    elif t.on_ground:
        phase = LegPhase.STANCE
    else:
        phase = LegPhase.SWING
    st = leg.last_status
    error = leg.last_error if st is None or st.error.severity != Severity.NONE else (
        ErrorRecord.NONE)
    return LegSnapshot(
        name=t.name, slave=leg.slave_num, leg=leg.leg_num, via=t.via, phase=phase,
        in_position=t.reached and t.via is not None, alpha=t.alpha_sent, speed=t.speed,
        error=error, enabled=t.enabled)
