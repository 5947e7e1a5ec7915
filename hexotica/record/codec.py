"""Telemetry values <-> the recordings' ROS 2 messages (as the dicts and objects that
``mcap-ros2-support`` encodes and decodes).

Theory of operation
-------------------
One :class:`~hexotica.node.telemetry.Snapshot` becomes one message on each per-snapshot topic
of :data:`hexotica.record.schemas.TOPICS` (the simulation's topics only when it has
``sim``), all with the same log time and the same MCAP ``sequence`` (the snapshot's number),
so a reader gathers them back by ``sequence``; :func:`snapshot` rebuilds the value from them.
A :class:`~hexotica.node.telemetry.Transaction` is one ``/hexotica/transactions`` message.

Stamps are wall-clock time, nanoseconds since the epoch, as ``ros2 bag`` writes them: the
recorder passes ``origin``, the wall-clock nanoseconds at run time 0, and a run time ``t``
(s) is stamped ``origin + t * 1e9``. The run's own time stays in the messages that carry
``t`` (``/hexotica/state``, ``/hexotica/transactions``), which is what the reader goes by, so
a recording stamped from 0 (before the origin was added) reads back the same.

What a ROS type cannot hold exactly is carried beside it: the time unrounded (``t``, besides
the header's nanosecond stamp), ``None`` as NaN (numbers) or -1 (the via point), a message
as its wire frame (which :func:`hexotica.proto.decode` turns back into the same message)
plus its fields as JSON for people. Headings travel as quaternions about z and come back
to within a few ulps.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import Any

from hexotica.control.body import Pose, Twist
from hexotica.control.posing import BodyPose
from hexotica.node.telemetry import (
    BodyTruth,
    BusFigures,
    JointSample,
    LegPhase,
    LegSnapshot,
    SimTruth,
    Snapshot,
    Transaction,
    Vec3,
    as_dict,
)
from hexotica.proto import (
    ErrorCode,
    ErrorRecord,
    Frame,
    Invalid,
    LocalProtocolError,
    Message,
    NakReason,
    Severity,
    decode,
    encode,
)
from hexotica.record.names import BASE_FRAME, ODOM_FRAME, ros_joint_name, sample_name
from hexotica.record.urdf import Joint

Msg = dict[str, Any]
_NAN = math.nan
_CODES = {int(c): c.name for c in ErrorCode}


def stamp(t: float, origin: int = 0) -> Msg:
    """The ``builtin_interfaces/Time`` of run time ``t`` (see :func:`time_ns`)."""
    ns = time_ns(t, origin)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def time_ns(t: float, origin: int = 0) -> int:
    """A run time (s) as the recordings' integer nanoseconds: ``origin`` (the wall-clock ns
    since the epoch at run time 0) plus ``t`` in ns."""
    return origin + max(0, round(t * 1e9))


def _header(t: float, frame: str, origin: int = 0) -> Msg:
    return {"stamp": stamp(t, origin), "frame_id": frame}


def _pose(p: Pose) -> Msg:
    half = 0.5 * p.heading
    return {"position": {"x": p.x, "y": p.y, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)}}


def _points(points: Sequence[Vec3]) -> list[Msg]:
    return [{"position": {"x": p[0], "y": p[1], "z": p[2]},
             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}} for p in points]


def _none(v: float | None) -> float:
    return _NAN if v is None else v


def _error(e: ErrorRecord) -> Msg:
    return {"severity": e.severity.name, "code": _CODES.get(e.num, ""), "num": e.num,
            "leg": e.leg, "angle": e.angle, "is_new": e.new}


def _leg(leg: LegSnapshot) -> Msg:
    return {"name": leg.name, "slave": leg.slave, "leg": leg.leg,
            "via": -1 if leg.via is None else leg.via, "phase": leg.phase.value,
            "in_position": leg.in_position, "alpha": leg.alpha, "speed": leg.speed,
            "error": _error(leg.error), "enabled": leg.enabled}


def _transform(header: Msg, joint: Joint, q: float = 0.0) -> Msg:
    (x, y, z), (qx, qy, qz, qw) = joint.transform(q)
    return {"header": header, "child_frame_id": joint.child,
            "transform": {"translation": {"x": x, "y": y, "z": z},
                          "rotation": {"x": qx, "y": qy, "z": qz, "w": qw}}}


def static_transforms(chain: Sequence[Joint], t: float, origin: int = 0) -> Msg:
    """The ``/tf_static`` message: the URDF's fixed joints (the feet)."""
    return {"transforms": [_transform(_header(t, j.parent, origin), j)
                           for j in chain if j.axis is None]}


def _twist_message(header: Msg, t: Twist | None) -> Msg:
    """A ``geometry_msgs/TwistStamped`` of body twist ``t`` (NaN for None)."""
    vx, vy, wz = (_NAN, _NAN, _NAN) if t is None else (t.vx, t.vy, t.wz)
    return {"header": header, "twist": {"linear": {"x": vx, "y": vy, "z": 0.0},
                                        "angular": {"x": 0.0, "y": 0.0, "z": wz}}}


def snapshot_messages(s: Snapshot, previous: Snapshot | None = None,
                      joints: Mapping[str, Joint] | None = None,
                      origin: int = 0,
                      twists: tuple[Twist | None, Twist | None] | None = None
                      ) -> list[tuple[str, Msg]]:
    """The (topic, message) pairs of snapshot ``s``; ``previous`` (the last snapshot
    recorded) decides which legs' errors changed (``/hexotica/errors``). With ``joints`` (the
    URDF's, by name) and a simulation, ``/tf`` also places every leg link at the measured
    joint angles, so a viewer draws the legs without a ``robot_state_publisher``. With
    ``twists``, the body twist measured up to ``s`` and the true one (None: not measured;
    :class:`~hexotica.control.odometry.BodyTwists`), they are on ``/hexotica/twist/*`` (the
    true one in a simulation). Headers are stamped ``origin`` + ``s.t``
    (:func:`time_ns`)."""
    t = s.t
    body = _header(t, BASE_FRAME, origin)
    odom = {"stamp": body["stamp"], "frame_id": ODOM_FRAME}
    half = 0.5 * s.pose.heading
    transforms = [{
        "header": odom, "child_frame_id": BASE_FRAME,
        "transform": {"translation": {"x": s.pose.x, "y": s.pose.y, "z": 0.0},
                      "rotation": {"x": 0.0, "y": 0.0, "z": math.sin(half),
                                   "w": math.cos(half)}}}]
    if joints is not None and s.sim is not None:
        headers = {BASE_FRAME: body}
        for j in s.sim.joints:
            joint = joints.get(ros_joint_name(j.name))
            if joint is not None:
                header = headers.get(joint.parent)
                if header is None:
                    header = headers[joint.parent] = {"stamp": body["stamp"],
                                                      "frame_id": joint.parent}
                transforms.append(_transform(header, joint, j.measured))
    out: list[tuple[str, Msg]] = [
        ("/tf", {"transforms": transforms}),
        ("/hexotica/pose/odometry", {"header": odom, "pose": _pose(s.pose)}),
        ("/hexotica/feet/commanded", {"header": body, "poses": _points(s.feet_commanded)}),
        ("/cmd_vel", _twist_message(body, s.command)),
        ("/hexotica/state", {"header": body, "t": t, "gait": s.gait, "walking": s.walking,
                             "speed": s.speed, "steps": s.steps, "cycles": s.cycles,
                             "lateness_p99_ms": _none(s.lateness_p99_ms)}),
        ("/hexotica/legs", {"header": body, "legs": [_leg(leg) for leg in s.legs]}),
        ("/hexotica/bus", {"header": body, "requests": s.bus.requests,
                           "replies": s.bus.replies, "retries": s.bus.retries,
                           "timeouts": s.bus.timeouts, "naks": s.bus.naks,
                           "unreachable": s.bus.unreachable, "broadcasts": s.bus.broadcasts,
                           "rtt_p50_ms": _none(s.bus.rtt_p50_ms),
                           "rtt_p99_ms": _none(s.bus.rtt_p99_ms)}),
    ]
    if s.body_pose is not None:  # the standing body posed over the nominal stance
        bp = s.body_pose
        out.append(("/hexotica/pose/body", {"header": body, "pose": {
            "position": {"x": bp.x, "y": bp.y, "z": bp.z},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(0.5 * bp.yaw),
                            "w": math.cos(0.5 * bp.yaw)}}}))
    before = {leg.name: leg.error for leg in previous.legs} if previous is not None else {}
    for leg in s.legs:
        if leg.error != before.get(leg.name, ErrorRecord.NONE):
            out.append(("/hexotica/errors", {"header": body, "leg": leg.name,
                                             "error": _error(leg.error)}))
    sim = s.sim
    if sim is not None:
        names = [ros_joint_name(j.name) for j in sim.joints]
        out += [
            ("/joint_states", {"header": body, "name": names,
                               "position": [j.measured for j in sim.joints],
                               "velocity": [j.velocity for j in sim.joints], "effort": []}),
            ("/joint_commands", {"header": body, "name": names,
                                 "position": [j.commanded for j in sim.joints],
                                 "velocity": [], "effort": []}),
            ("/hexotica/motor_words", {"header": body, "name": names,
                                       "word": bytes(j.motor_word for j in sim.joints)}),
            ("/hexotica/pose/truth", {"header": odom, "pose": _pose(sim.pose)}),
            ("/hexotica/feet/true", {"header": body, "poses": _points(sim.feet)}),
            ("/hexotica/sim", {"header": body, "on_ground": list(sim.on_ground),
                               "stability_margin": sim.stability_margin,
                               **_body_truth(sim.body)}),
        ]
    if twists is not None:  # what the body did, beside /cmd_vel
        measured, truth = twists
        out.append(("/hexotica/twist/measured", _twist_message(body, measured)))
        if sim is not None:
            out.append(("/hexotica/twist/truth", _twist_message(body, truth)))
    return out


def _body_truth(b: BodyTruth | None) -> dict[str, Any]:
    """The physics fields of /hexotica/sim (SimTruth.msg)."""
    if b is None:
        return {"physics": False, "height": math.nan, "roll": math.nan, "pitch": math.nan,
                "slip": [], "body_on_floor": False}
    return {"physics": True, "height": b.height, "roll": b.roll, "pitch": b.pitch,
            "slip": list(b.slip), "body_on_floor": b.body_on_floor}


def _frame(addr: int, message: Message | None, reply: bool) -> bytes:
    if message is None or isinstance(message, Invalid):
        return b""
    try:
        return encode(Frame(addr, 0, message, reply=reply, broadcast=addr == 0 and not reply))
    except LocalProtocolError:
        return b""


def _fields(message: Message | None) -> str:
    if message is None:
        return ""
    data = as_dict(message)
    data.pop("type", None)
    return json.dumps(data, separators=(", ", ": "))


@lru_cache(maxsize=4096)
def _described(addr: int, message: Message | None, reply: bool) -> tuple[str, str, bytes]:
    # A walk repeats a few hundred distinct messages: each is described once.
    kind = "" if message is None else type(message).__name__
    return kind, _fields(message), _frame(addr, message, reply)


def transaction_message(tx: Transaction, origin: int = 0) -> Msg:
    """The ``/hexotica/transactions`` message of ``tx`` (stamped ``origin`` + ``tx.t``)."""
    reply = tx.reply
    request_type, request, request_frame = _described(tx.addr, tx.request, False)
    reply_type, reply_fields, reply_frame = _described(tx.addr, reply, True)
    return {"header": _header(tx.t, "", origin), "t": tx.t, "addr": tx.addr,
            "request_type": request_type, "request": request, "request_frame": request_frame,
            "reply_type": reply_type, "reply": reply_fields, "reply_frame": reply_frame,
            "attempts": tx.attempts, "timeout": reply is None and tx.addr != 0,
            "nak": reply_type == "Nak", "rtt": tx.rtt}


# -- back from decoded messages (objects with the fields as attributes) --------------------


def _opt(v: float) -> float | None:
    return None if math.isnan(v) else v


def _heading(q: Any) -> float:
    h = 2.0 * math.atan2(q.z, q.w)
    return (h + math.pi) % (2.0 * math.pi) - math.pi


def _pose_of(p: Any) -> Pose:
    return Pose(p.position.x, p.position.y, _heading(p.orientation))


def _body_pose_of(p: Any) -> BodyPose:
    return BodyPose(p.position.x, p.position.y, p.position.z, _heading(p.orientation))


def _vecs(poses: Any) -> tuple[Vec3, ...]:
    return tuple((p.position.x, p.position.y, p.position.z) for p in poses)


def _error_of(e: Any) -> ErrorRecord:
    return ErrorRecord(e.num, e.leg, e.angle, Severity[e.severity], e.is_new)


def _leg_of(m: Any) -> LegSnapshot:
    return LegSnapshot(name=m.name, slave=m.slave, leg=m.leg,
                       via=None if m.via < 0 else m.via, phase=LegPhase(m.phase),
                       in_position=m.in_position, alpha=m.alpha, speed=m.speed,
                       error=_error_of(m.error), enabled=m.enabled)


def snapshot(group: Mapping[str, Any], hips: tuple[Vec3, ...]) -> Snapshot:
    """The snapshot whose messages (topic -> decoded message) are ``group``; ``hips`` are
    the robot's (from the recording's metadata)."""
    state, bus, legs = group["/hexotica/state"], group["/hexotica/bus"], group["/hexotica/legs"]
    cmd = group["/cmd_vel"].twist
    sim = None
    if "/hexotica/sim" in group:
        js, jc = group["/joint_states"], group["/joint_commands"]
        words = bytes(group["/hexotica/motor_words"].word)
        joints = tuple(
            JointSample(sample_name(name), jc.position[i], js.position[i], js.velocity[i],
                        words[i])
            for i, name in enumerate(js.name))
        extra = group["/hexotica/sim"]
        pose = _pose_of(group["/hexotica/pose/truth"].pose)
        on_ground = tuple(bool(g) for g in extra.on_ground)
        body_truth = None
        if getattr(extra, "physics", False):  # a recording before the physics fields has none
            body_truth = BodyTruth(pose, extra.height, extra.roll, extra.pitch, on_ground,
                                   tuple(float(v) for v in extra.slip),
                                   bool(extra.body_on_floor))
        sim = SimTruth(pose=pose, feet=_vecs(group["/hexotica/feet/true"].poses),
                       on_ground=on_ground, joints=joints,
                       stability_margin=extra.stability_margin, body=body_truth)
    return Snapshot(
        t=state.t, gait=state.gait, walking=state.walking,
        command=Twist(cmd.linear.x, cmd.linear.y, cmd.angular.z), speed=state.speed,
        steps=state.steps, cycles=state.cycles,
        pose=_pose_of(group["/hexotica/pose/odometry"].pose),
        legs=tuple(_leg_of(m) for m in legs.legs), hips=hips,
        feet_commanded=_vecs(group["/hexotica/feet/commanded"].poses),
        bus=BusFigures(bus.requests, bus.replies, bus.retries, bus.timeouts, bus.naks,
                       bus.unreachable, bus.broadcasts, _opt(bus.rtt_p50_ms),
                       _opt(bus.rtt_p99_ms)),
        lateness_p99_ms=_opt(state.lateness_p99_ms), sim=sim,
        body_pose=_body_pose_of(group["/hexotica/pose/body"].pose)
        if "/hexotica/pose/body" in group else None)


def _twist_of(m: Any) -> Twist | None:
    """The body twist of a decoded ``/hexotica/twist/*`` message; None if not measured."""
    tw = m.twist
    if math.isnan(tw.linear.x):
        return None
    return Twist(tw.linear.x, tw.linear.y, tw.angular.z)


def twists(group: Mapping[str, Any]) -> tuple[Twist | None, Twist | None] | None:
    """The measured and the true body twist in a snapshot's messages ``group`` (either None
    while not measured, the truth without a simulation); None for a recording made before
    ``/hexotica/twist/measured`` was."""
    measured = group.get("/hexotica/twist/measured")
    if measured is None:
        return None
    truth = group.get("/hexotica/twist/truth")
    return _twist_of(measured), None if truth is None else _twist_of(truth)


def _message_of(kind: str, fields: str, frame: bytes) -> Message | None:
    if not kind:
        return None
    if frame:
        return decode(frame).message
    if kind == "Invalid":
        data = json.loads(fields)
        return Invalid(int(data["instruction"]), NakReason(int(data["reason"])))
    raise ValueError(f"a {kind} message was recorded without its frame")


def transaction(m: Any) -> Transaction:
    """The transaction a decoded ``/hexotica/transactions`` message holds."""
    request = _message_of(m.request_type, m.request, bytes(m.request_frame))
    if request is None:
        raise ValueError("a transaction was recorded without its request")
    return Transaction(t=m.t, addr=m.addr, request=request,
                       reply=_message_of(m.reply_type, m.reply, bytes(m.reply_frame)),
                       attempts=m.attempts, rtt=m.rtt)
