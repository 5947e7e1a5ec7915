"""What the page is sent: the robot's geometry once, then one frame per snapshot shown.

Theory of operation
-------------------
The page does no robotics: every number it draws is computed here, in the frames of
:mod:`hexotica.control.body` (REP 103: x forward, y left, z up, metres, radians), so the
kinematics has one home and the script only scales and strokes. Three kinds of message go to
the page, all JSON objects with a ``type``:

- ``hello`` (:meth:`Framer.hello`), once per connection: the legs' names, the hips and body
  outline, each leg's member lengths and via points in its side-view plane, the key table.
- ``frame`` (:meth:`Framer.frame`): the fields of one :class:`~hexotica.node.telemetry.
  Snapshot` that the page shows (as :func:`~hexotica.node.telemetry.as_dict` names them, numbers
  rounded to 5 decimals; of ``sim`` only the true pose and the stability margin), plus what
  the page draws from it: ``feet`` (true feet in a simulation, else the via points commanded;
  body frame), ``ground`` (which of them stand), ``support`` (indices of the standing feet
  around their convex hull: the support polygon), ``side`` (per leg, the knee and foot in the
  leg's vertical plane: ``r`` outward from the hip axis, ``z`` up; from the measured joints in
  a simulation, else inverse kinematics of the commanded foot), ``errors`` (the latched
  error's name per leg), and ``twist``: the commanded twist beside the body's measured one
  (:class:`~hexotica.control.odometry.BodyTwists`, from the odometry and, in a simulation,
  the true pose, over the last ``window`` seconds; None until measured). Built by hand, not
  by ``as_dict``: a third of the time, half the bytes (``hexotica bench view`` measures it).
- ``history`` (:class:`History`): the body's track so far and the last ``window`` seconds of
  leg phases, so a page that connects late still draws the track and the gait diagram. The
  History also measures the body's twist from every snapshot it is given (the frame's
  ``twist``).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import Any

from hexotica.control import kinematics
from hexotica.control.body import Pose, Twist, hip, to_leg
from hexotica.control.description import LegId, Module, RobotDescription, Side
from hexotica.control.odometry import BodyTwists
from hexotica.control.stability import hull_indices
from hexotica.node.telemetry import BodyTruth, LegPhase, LegSnapshot, Snapshot, as_dict
from hexotica.node.teleop import BROWSER_KEYS, KEYS
from hexotica.proto import ErrorCode

#: seconds of leg phases the gait diagram keeps
PHASE_WINDOW = 12.0
#: the track keeps a point each time the body moved this far (m) ...
TRACK_STEP = 0.003
#: ... and at most this many points (oldest dropped)
TRACK_POINTS = 20_000

Point = tuple[float, float]
#: a twist for the page: [vx, vy, wz] (m/s, rad/s), or None where not measured
Components = list[float | None] | None


def leg_id(name: str) -> LegId:
    """``"FRONT RIGHT"`` -> the :class:`LegId`; ValueError for another name."""
    module, _, side = name.partition(" ")
    try:
        return LegId(Module[module], Side[side])
    except KeyError:
        raise ValueError(f"not a leg name: {name!r}") from None


def _plane(p: Sequence[float]) -> Point:
    """A leg-frame point in the leg's vertical plane: (outward distance from the hip axis, z)."""
    return (math.hypot(p[0], p[1]), p[2])


def _error_name(num: int) -> str:
    try:
        return ErrorCode(num).name
    except ValueError:
        return f"error {num}"


class Framer:
    """Turns snapshots of the robot ``desc`` describes into the page's messages."""

    def __init__(self, desc: RobotDescription) -> None:
        self.desc = desc
        self._ids: dict[str, LegId] = {}
        self._limits = [(desc.leg.joint_min[j], desc.leg.joint_max[j]) for j in range(3)]

    def _id(self, name: str) -> LegId:
        ident = self._ids.get(name)
        if ident is None:
            ident = self._ids[name] = leg_id(name)
        return ident

    def hello(self, mode: str, **extra: Any) -> dict[str, Any]:
        """The first message of a connection (``mode`` "live" or "replay")."""
        desc = self.desc
        g = desc.leg.geometry
        legs = [ident for spec in desc.slaves for ident in spec.legs]
        keys = {browser: KEYS[name].value for browser, name in BROWSER_KEYS.items()}
        keys.update({k: a.value for k, a in KEYS.items() if len(k) == 1})
        return {
            "type": "hello",
            "mode": mode,
            "legs": [f"{i.module.value} {i.side.value}" for i in legs],
            "hips": [hip(desc, i)[:2] for i in legs],
            "body": {"length": desc.body_length, "width": desc.body_width},
            "geometry": {"coxa": g.coxa, "length_1": g.length_1, "length_2": g.length_2},
            "via_points": [_plane(p) for p in desc.leg.via_points],
            "keys": keys,
            **extra,
        }

    def frame(self, snap: Snapshot, twists: BodyTwists | None = None,
              **extra: Any) -> dict[str, Any]:
        """The page's frame for ``snap`` (lengths rounded to 10 um, angles to 10 urad);
        ``twists``: the body's twist measured up to ``snap`` (None: not measured)."""
        sim = snap.sim
        if sim is not None:
            feet = list(sim.feet)
            ground = list(sim.on_ground)
        else:
            feet = list(snap.feet_commanded)
            ground = [leg.phase is LegPhase.STANCE for leg in snap.legs]
        standing = [i for i, on in enumerate(ground) if on and i < len(feet)]
        hull = hull_indices([(feet[i][0], feet[i][1]) for i in standing])
        side = []
        for i, leg in enumerate(snap.legs):
            ident = self._id(leg.name)
            target = to_leg(self.desc, ident, snap.feet_commanded[i])
            if sim is not None:
                q = [j.measured for j in sim.joints[3 * i:3 * i + 3]]
            else:
                q = [float(v) for v in kinematics.inverse(self.desc.leg.geometry, target).q]
            side.append(self._side(q, target))
        c = snap.command
        return {
            "type": "frame",
            "t": _r(snap.t),
            "gait": snap.gait,
            "walking": snap.walking,
            "command": _twist(c),
            "twist": _twists(c, twists),
            "speed": _r(snap.speed),
            "steps": snap.steps,
            "cycles": snap.cycles,
            "pose": _pose(snap.pose),
            "legs": [_leg(leg) for leg in snap.legs],
            "feet_commanded": [_vec(p) for p in snap.feet_commanded],
            "bus": as_dict(snap.bus),
            "lateness_p99_ms": _r(snap.lateness_p99_ms),
            "sim": None if sim is None else {"pose": _pose(sim.pose),
                                             "stability_margin": _r(sim.stability_margin),
                                             "body": _body(sim.body)},
            "feet": [_vec(p) for p in feet],
            "ground": ground,
            "support": [standing[k] for k in hull],
            "side": side,
            "errors": [None if leg.error.num == 0 else _error_name(leg.error.num)
                       for leg in snap.legs],
            # the standing body over the nominal stance while a pose holds (pose_body)
            "body_pose": None if (bp := snap.body_pose) is None else {
                "x": _r(bp.x), "y": _r(bp.y), "z": _r(bp.z), "yaw": _r(bp.yaw)},
            **as_dict(extra),
        }

    def _side(self, q: Sequence[float], target: Sequence[float]) -> dict[str, list[float | None]]:
        g = self.desc.leg.geometry
        _, q1, q2 = q
        knee = (g.coxa + g.length_1 * math.cos(q1), g.length_1 * math.sin(q1))
        foot = (knee[0] + g.length_2 * math.cos(q1 + q2), knee[1] + g.length_2 * math.sin(q1 + q2))
        return {"femur": [_r(g.coxa), 0.0], "knee": _vec(knee), "foot": _vec(foot),
                "target": _vec(_plane(target))}


def _body(b: BodyTruth | None) -> dict[str, Any] | None:
    """The physical body (``--physics``): height (m), roll and pitch (rad), the fastest stance
    foot's slip (m/s), whether the body touches the floor; None without physics."""
    if b is None:
        return None
    slips = [v for v in b.slip if math.isfinite(v)]
    return {"height": _r(b.height), "roll": _r(b.roll), "pitch": _r(b.pitch),
            "slip": _r(max(slips)) if slips else None, "on_floor": b.body_on_floor}


def _twist(t: Twist | None) -> dict[str, float | None] | None:
    return None if t is None else {"vx": _r(t.vx), "vy": _r(t.vy), "wz": _r(t.wz)}


def _components(t: Twist | None) -> Components:
    return None if t is None else [_r(t.vx), _r(t.vy), _r(t.wz)]


def _twists(command: Twist, twists: BodyTwists | None) -> dict[str, Any]:
    """The commanded twist and the measured ones (m/s, rad/s; body frame), side by side."""
    return {"command": _twist(command),
            "measured": None if twists is None else _twist(twists.measured),
            "truth": None if twists is None else _twist(twists.truth),
            "window": None if twists is None else twists.window}


def _r(v: float | None) -> float | None:
    """A number for JSON: rounded to 5 decimals; None for None and non-finite values."""
    return round(v, 5) if v is not None and math.isfinite(v) else None


def _vec(p: Sequence[float]) -> list[float | None]:
    return [_r(v) for v in p]


def _pose(p: Pose) -> dict[str, float | None]:
    return {"x": _r(p.x), "y": _r(p.y), "heading": _r(p.heading)}


def _leg(leg: LegSnapshot) -> dict[str, Any]:
    e = leg.error
    return {"name": leg.name, "slave": leg.slave, "leg": leg.leg, "via": leg.via,
            "phase": leg.phase.value, "in_position": leg.in_position, "alpha": _r(leg.alpha),
            "speed": leg.speed, "enabled": leg.enabled,
            "error": {"severity": e.severity.name, "num": int(e.num), "angle": int(e.angle)}}


class History:
    """The body's track (odometry and, in a simulation, ground truth) and the recent phases."""

    def __init__(self, window: float = PHASE_WINDOW) -> None:
        self.window = window
        self.track: deque[tuple[float, float, float]] = deque(maxlen=TRACK_POINTS)
        self.truth: deque[tuple[float, float, float]] = deque(maxlen=TRACK_POINTS)
        self.phases: deque[tuple[float, list[str]]] = deque()
        #: the body's twist measured from the snapshots added, and the last ``window``
        #: seconds of it beside the command: (t, command, measured, truth), each (vx, vy, wz)
        self.twists = BodyTwists()
        self.twist_log: deque[tuple[float, Components, Components, Components]] = deque()

    def clear(self) -> None:
        self.twists.clear()
        self.twist_log.clear()
        self.track.clear()
        self.truth.clear()
        self.phases.clear()

    def add(self, snap: Snapshot) -> None:
        tw = self.twists
        tw.feed(snap.t, snap.pose, None if snap.sim is None else snap.sim.pose)
        log = self.twist_log
        log.append((snap.t, _components(snap.command), _components(tw.measured),
                    _components(tw.truth)))
        while log and log[0][0] < snap.t - self.window:
            log.popleft()
        _extend(self.track, snap.t, snap.pose.x, snap.pose.y)
        if snap.sim is not None:
            _extend(self.truth, snap.t, snap.sim.pose.x, snap.sim.pose.y)
        phases = [leg.phase.value for leg in snap.legs]
        if not self.phases or self.phases[-1][1] != phases:
            self.phases.append((snap.t, phases))
        # keep the entry that was in force when the window starts
        while len(self.phases) > 1 and self.phases[1][0] < snap.t - self.window:
            self.phases.popleft()

    def message(self) -> dict[str, Any]:
        return {"type": "history", "track": list(self.track), "truth": list(self.truth),
                "phases": [[t, p] for t, p in self.phases], "window": self.window,
                "twists": [list(entry) for entry in self.twist_log]}


def _extend(track: deque[tuple[float, float, float]], t: float, x: float, y: float) -> None:
    if track:
        _, lx, ly = track[-1]
        if math.hypot(x - lx, y - ly) < TRACK_STEP:
            return
    track.append((t, x, y))
