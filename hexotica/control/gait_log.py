"""The log of a gait: every command it sent and every position a leg reported, in time order.

The gait diagram, the odometry, the recordings and the tests read the log, never the slaves.
The via points are named here, the lowest module that needs them (docs/control.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

#: the via points (docs/control.md): 0 touch-down ahead, 1 lift-off behind, 2 raised behind,
#: 3 raised ahead. The stance stroke is 0 -> 1; the swing is 1 -> 2 -> 3 -> 0.
TOUCH_DOWN, LIFT_OFF, RAISED_BEHIND, RAISED_AHEAD = 0, 1, 2, 3


@dataclass(frozen=True, slots=True)
class GaitEvent:
    """One line of the log: at loop time ``t``, leg ``leg`` was sent (``"move"``) or reported
    (``"reached"``) via point ``via``."""

    t: float
    leg: int
    kind: str
    via: int
    speed: int = 0  # mm/s, of a move
    alpha: float = 0.0  # rad, the leg's direction of travel when the move was sent


@dataclass
class GaitLog:
    """The commands a gait sent and the positions the legs reported, in time order."""

    names: list[str]
    events: list[GaitEvent] = field(default_factory=list)
    #: called with every event as it is added (the Robot's odometer listens here)
    listeners: list[Callable[[GaitEvent], None]] = field(default_factory=list, repr=False)

    def add(self, t: float, leg: int, kind: str, via: int, speed: int = 0,
            alpha: float = 0.0) -> None:
        ev = GaitEvent(t, leg, kind, via, speed, alpha)
        self.events.append(ev)
        for listener in self.listeners:
            listener(ev)

    def __repr__(self) -> str:
        return f"GaitLog({len(self.names)} legs, {len(self.events)} events)"

    def rebase(self, origin: float) -> None:
        """Count every time from ``origin`` (a loop time) instead of the loop's zero."""
        self.events = [GaitEvent(e.t - origin, e.leg, e.kind, e.via, e.speed, e.alpha)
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
