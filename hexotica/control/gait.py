"""What the tripod and ripple gaits share: remote legs as proxies, per-leg bookkeeping, the log.

Theory of operation
-------------------
A gait runs on the master and sees the legs only through proxies with the LEG_INFO.LIB surface
(:class:`LegProxy`: ``move``, ``stop``, ``in_position``, ...; the real ones are
:class:`~hexotica.control.leg_info.LegInfo`); it knows nothing of the bus. Its handler is one
coroutine *step* that the master's main loop calls again and again (a
:class:`~hexotica.runtime.FixedRateTask`, 50 Hz by default). A step never waits for
a leg: it sends the moves that are due, asks the legs it is waiting for whether they are in
position (``leg_info_chk_pos``, which also re-sends a move a crashed slave forgot), and returns.
Each proxy call is bounded by the master's reply deadline and retries, so a step is bounded too.
A leg that reports a STOP error (``LegErrorLatched``) is resumed with a fresh move, which clears
it, and the fault is kept in ``faults``; anything else a proxy raises (a NAK, an unreachable
slave, a FATAL error) ends the step and is the master's to handle.

Each leg has a :class:`LegTrack`: the via point it was last sent, and whether (and when) it
reported being there; a new via point is only ever sent to a leg that reported the last one.
Both gaits are sequences of *phases* (their tables are in :mod:`~hexotica.control.tripod` and
:mod:`~hexotica.control.ripple`); a phase ends when every leg it waits for has reported the last
via point of its part of the phase. A phase that takes longer than ``step_timeout`` (loop time)
raises :class:`StepTimeout` naming each late leg, the via point it was sent and for how long:
the master decides what to do (the walk stops the robot and says so).

Polling follows the seed's ``tripod_chk_pos``: a group of legs is asked in order and the check
stops at the first leg that is not in position; a leg that has reported in position is not asked
again until it is sent a new via point. So a step costs at most one unanswered poll per group
plus the legs that just arrived, which keeps the bus well below saturation at 50 Hz.

Every command and every report is written to a :class:`GaitLog` with the loop time: the gait
diagram, the odometry and the tests read it, never the slaves.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

from hexotica.control.description import Module, Side
from hexotica.control.leg_info import LegErrorLatched
from hexotica.errors import HexoticaError
from hexotica.proto import ErrorRecord, Severity, SndStatus

#: the via points (docs/control.md): 0 touch-down ahead, 1 lift-off behind, 2 raised behind,
#: 3 raised ahead. The stance stroke is 0 -> 1; the swing is 1 -> 2 -> 3 -> 0.
TOUCH_DOWN, LIFT_OFF, RAISED_BEHIND, RAISED_AHEAD = 0, 1, 2, 3
#: the highest foot speed on the wire (PROTOCOL.md: one byte, mm/s)
MAX_SPEED = 255


Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Paths:
    """Lengths (m) of the foot's paths between the via points, which set the speed ratios."""

    stance: float = 0.06  # 0 -> 1
    lift: float = 0.03  # 1 -> 2
    forward: float = 0.06  # 2 -> 3
    lower: float = 0.03  # 3 -> 0

    @classmethod
    def of(cls, via_points: Sequence[Vec3]) -> Paths:
        """The paths of four via points (the robot description's ``leg.via_points``)."""
        p = via_points
        return cls(math.dist(p[0], p[1]), math.dist(p[1], p[2]), math.dist(p[2], p[3]),
                   math.dist(p[3], p[0]))

    @property
    def swing(self) -> float:
        return self.lift + self.forward + self.lower


def foot_speed(mm_s: float) -> int:
    """A foot speed for the wire: whole mm/s, 1..255."""
    return max(1, min(MAX_SPEED, round(mm_s)))


class LegProxy(Protocol):
    """The master's view of one remote leg (LEG_INFO.LIB's ``leg_info``)."""

    @property
    def side(self) -> Side: ...

    @property
    def module(self) -> Module: ...

    async def move(self, via: int, speed: int) -> None: ...

    async def start(self, speed: int) -> None: ...

    async def stop(self) -> None: ...

    async def status(self) -> SndStatus: ...

    async def in_position(self) -> bool: ...

    async def resume(self) -> None: ...


class StepTimeout(HexoticaError):
    """A gait phase did not finish in time; ``late`` holds (leg name, via point, seconds)."""

    def __init__(self, gait: str, phase: int, late: Sequence[tuple[str, int, float]]) -> None:
        self.gait = gait
        self.phase = phase
        self.late = list(late)
        legs = ", ".join(f"{name} (via {via}, {secs:.2f} s)" for name, via, secs in self.late)
        super().__init__(f"{gait}: phase {phase} timed out; late: {legs}")


def leg_name(leg: LegProxy) -> str:
    """``"FRONT RIGHT"``: how the log and the messages name a leg."""
    return f"{leg.module.value} {leg.side.value}"


@dataclass(frozen=True, slots=True)
class GaitEvent:
    """One line of the log: at loop time ``t``, leg ``leg`` was sent (``"move"``) or reported
    (``"reached"``) via point ``via``."""

    t: float
    leg: int
    kind: str
    via: int
    speed: int = 0  # mm/s, of a move


@dataclass
class GaitLog:
    """The commands a gait sent and the positions the legs reported, in time order."""

    names: list[str]
    events: list[GaitEvent] = field(default_factory=list)

    def add(self, t: float, leg: int, kind: str, via: int, speed: int = 0) -> None:
        self.events.append(GaitEvent(t, leg, kind, via, speed))

    def rebase(self, origin: float) -> None:
        """Count every time from ``origin`` (a loop time) instead of the loop's zero."""
        self.events = [GaitEvent(e.t - origin, e.leg, e.kind, e.via, e.speed)
                       for e in self.events]

    def segments(self, end: float) -> list[list[tuple[float, float, str]]]:
        """Per leg, the intervals ``(start, stop, state)`` up to ``end``; ``state`` is
        ``"stance"`` (on the ground: pushing 0 -> 1 or standing at 0 or 1), ``"swing"``
        (sent to 2 or 3, or to 0 from the air) or ``"idle"`` (before its first report)."""
        out: list[list[tuple[float, float, str]]] = [[] for _ in self.names]
        state = ["idle"] * len(self.names)
        since = [self.events[0].t if self.events else 0.0] * len(self.names)
        for ev in self.events:
            new = _state_after(state[ev.leg], ev)
            if new != state[ev.leg]:
                if ev.t > since[ev.leg]:
                    out[ev.leg].append((since[ev.leg], ev.t, state[ev.leg]))
                state[ev.leg], since[ev.leg] = new, ev.t
        for i in range(len(self.names)):
            if end > since[i]:
                out[i].append((since[i], end, state[i]))
        return out

    def strokes(self) -> list[tuple[int, float, float]]:
        """Completed stance strokes ``(leg, sent, reported)``: a move to via 1 sent to a leg
        that had reported being at via 0, and the time it reported being at via 1."""
        return self._strokes()[0]

    def _strokes(self) -> tuple[list[tuple[int, float, float]], dict[int, tuple[float, int]]]:
        done: list[tuple[int, float, float]] = []
        last: dict[int, int] = {}
        pending: dict[int, tuple[float, int]] = {}  # leg -> (sent, speed mm/s)
        for ev in self.events:
            if ev.kind == "move":
                if ev.via == LIFT_OFF and last.get(ev.leg) == TOUCH_DOWN:
                    pending[ev.leg] = (ev.t, ev.speed)
                else:
                    pending.pop(ev.leg, None)
            else:
                last[ev.leg] = ev.via
                if ev.via == LIFT_OFF and ev.leg in pending:
                    done.append((ev.leg, pending.pop(ev.leg)[0], ev.t))
        return done, pending

    def odometry(self, stroke: float, end: float) -> float:
        """Body distance along the direction of travel, estimated from the stance strokes.

        A foot on the ground does not slip, so the body moves by what its stance feet push:
        at any time the body's speed is the sum of the pushing feet's speeds (each stroke of
        length ``stroke`` spread evenly over its sent..reported interval) divided by the
        number of feet on the ground (a rigid body's least-squares fit when some feet stand
        still). Integrated piecewise over the log up to ``end``. A stroke still under way at
        ``end`` counts at its commanded speed (or, if it is overdue, spread up to ``end``).
        """
        return self.odometry_series(stroke, end)[-1][1]

    def odometry_series(self, stroke: float, end: float) -> list[tuple[float, float]]:
        """:meth:`odometry` as ``(time, distance so far)`` at every change of speed."""
        changes: list[tuple[float, float, int]] = []  # (time, d(push speed sum), d(on ground))
        done, open_ = self._strokes()
        spans = [(t0, t1) for _, t0, t1 in done]
        spans += [(t0, max(end, t0 + stroke / (v / 1000.0))) for t0, v in open_.values() if v > 0]
        for t0, t1 in spans:
            if t1 > t0:
                v = stroke / (t1 - t0)
                changes += [(t0, v, 0), (t1, -v, 0)]
        for segs in self.segments(end):
            for a, b, state in segs:
                if state == "stance":
                    changes += [(a, 0.0, 1), (b, 0.0, -1)]
        changes.sort(key=lambda c: c[0])
        changes = [c for c in changes if c[0] < end]
        out = [(changes[0][0] if changes else 0.0, 0.0)]
        dist, push, ground = 0.0, 0.0, 0
        prev = out[0][0]
        for t, dv, dg in [*changes, (end, 0.0, 0)]:
            if ground > 0 and t > prev:
                dist += push / ground * (t - prev)
                out.append((t, dist))
            push, ground, prev = push + dv, ground + dg, t
        return out


def _state_after(state: str, ev: GaitEvent) -> str:
    if ev.kind == "reached":
        return "stance" if ev.via in (TOUCH_DOWN, LIFT_OFF) else "swing"
    if ev.via in (RAISED_BEHIND, RAISED_AHEAD):
        return "swing"
    # Sent to 0 or 1: a foot in the air stays in the swing until it reports touching down, a
    # foot on the ground stays in the stance (pushing), a leg not yet placed stays idle.
    return state


class LegTrack:
    """A gait's bookkeeping for one leg: the via point last sent, and whether and when the leg
    reported being there."""

    __slots__ = ("index", "leg", "name", "reached", "reported", "reported_at", "sent_at", "speed",
                 "via")

    def __init__(self, index: int, leg: LegProxy) -> None:
        self.index = index
        self.leg = leg
        self.name = leg_name(leg)
        self.via: int | None = None  # the via point last sent (None: none yet)
        self.speed = 0
        self.reached = True  # nothing outstanding
        self.sent_at = 0.0
        self.reported: int | None = None  # the via point it last reported being at
        self.reported_at = -math.inf

    @property
    def done(self) -> bool:
        """Reported being at the last via point it was sent."""
        return self.reached


class GaitBase:
    """The machinery of a gait over ``legs``; :mod:`tripod` and :mod:`ripple` add the tables."""

    #: the gait's name, for messages and the summary
    name = "gait"
    #: phases in one full cycle
    phases_per_cycle = 1
    #: how long one phase should take at the commanded speeds, seconds (the gaits set it)
    nominal_phase = 0.0

    def __init__(self, legs: Sequence[LegProxy], *, step_timeout: float) -> None:
        if not step_timeout > 0:
            raise ValueError(f"step_timeout must be positive, got {step_timeout}")
        self.tracks = [LegTrack(i, leg) for i, leg in enumerate(legs)]
        self.step_timeout = step_timeout
        self.log = GaitLog([t.name for t in self.tracks])
        #: handler calls so far, phases completed (the start-up phase excluded)
        self.calls = 0
        self.steps = 0
        #: STOP errors the legs reported, and were resumed from: (time, leg name, record)
        self.faults: list[tuple[float, str, ErrorRecord]] = []
        self._phase_started: float | None = None

    @property
    def cycles(self) -> int:
        """Full gait cycles completed."""
        return self.steps // self.phases_per_cycle

    def track(self, module: Module, side: Side) -> LegTrack:
        """The track of the leg at (module, side); KeyError if there is none."""
        for t in self.tracks:
            if t.leg.module is module and t.leg.side is side:
                return t
        raise KeyError(f"no {module.value} {side.value} leg among the gait's legs")

    @staticmethod
    def now() -> float:
        return asyncio.get_running_loop().time()

    async def send(self, track: LegTrack, via: int, speed: int) -> None:
        """Send ``track``'s leg to ``via`` at ``speed`` mm/s now (``leg_info_move``)."""
        speed = foot_speed(speed)
        await track.leg.move(via, speed)
        track.via, track.speed, track.reached = via, speed, False
        track.sent_at = self.now()
        self.log.add(track.sent_at, track.index, "move", via, speed)

    async def poll(self, track: LegTrack) -> bool:
        """Ask a travelling leg whether it is in position (``leg_info_chk_pos``: the proxy
        re-sends the move if the slave forgot it); log the arrival. True if it has arrived."""
        if track.reached:
            return True
        try:
            arrived = await track.leg.in_position()
        except LegErrorLatched as exc:
            if exc.severity is not Severity.STOP:
                raise
            # The leg stopped on a STOP error, which this very status reported: a fresh move
            # clears it (PROTOCOL.md section 4). If the fault persists the phase times out.
            self.faults.append((self.now(), track.name, exc.error))
            await track.leg.resume()
            return False
        if not arrived:
            return False
        via = track.via if track.via is not None else 0
        track.reached, track.reported, track.reported_at = True, via, self.now()
        self.log.add(track.reported_at, track.index, "reached", via)
        return True

    async def group_in_position(self, group: Sequence[LegTrack]) -> bool:
        """Whether every leg of ``group`` is in position (seed ``tripod_chk_pos``): asks the
        legs still travelling, in order, and stops at the first that is not there."""
        for track in group:
            if not await self.poll(track):
                return False
        return True

    def begin_phase(self) -> None:
        self._phase_started = self.now()

    async def check_timeout(self, waiting: Iterable[LegTrack], phase: int) -> None:
        """Raise :class:`StepTimeout` if the phase has run longer than ``step_timeout``; every
        leg still awaited is asked once more first, so only legs really not there are named."""
        if self._phase_started is None:
            return
        if self.now() - self._phase_started <= self.step_timeout:
            return
        late = []
        for t in waiting:
            if not t.done and not await self.poll(t):
                late.append((t.name, t.via if t.via is not None else -1, self.now() - t.sent_at))
        if late:
            raise StepTimeout(self.name, phase, late)

    async def stop(self) -> None:
        """Stop every leg (``leg_info_stop``)."""
        for t in self.tracks:
            await t.leg.stop()
            t.reached = True
