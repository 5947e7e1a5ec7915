"""Teleoperation: the keys of ``hexotica drive`` and the live view's buttons, as one table.

A :class:`Teleop` holds the operator's command (a :class:`~hexotica.node.telemetry.Twist` and
a gait) and turns one named action into the call to make on the robot. The terminal
(``hexotica drive``) and the browser page (``--view``) both use :data:`KEYS` and
:meth:`Teleop.act`, so a key does the same thing everywhere.

Velocities step by ``STEP_V`` (m/s) and ``STEP_W`` (rad/s) per key press, clamped to
``MAX_V`` / ``MAX_W`` (what the packaged robot's joints can follow: the stance speed of the
fastest foot stays under 255 mm/s); "faster" and "slower" scale the whole twist.

The pose keys (i/k forward/back, j/l left/right, u/o turn left/right, h home) step the standing
body's pose (``Robot.pose_body``, REP 103) by ``POSE_STEP`` (m) or ``POSE_STEP_YAW`` (rad) from
where it stands (``Robot.body_pose``); the robot refuses a pose outside its reach, or while it
walks, and says why. A drive key past ``Robot.limits`` drives at the envelope's edge
(:func:`within`), on the terminal and on the page.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace

from hexotica.control.body import Twist
from hexotica.control.posing import BodyPose
from hexotica.control.steer import Limits, Steering

#: per key press
STEP_V = 0.01  # m/s
STEP_W = 0.1  # rad/s
#: the largest command the keys give
MAX_V = 0.08  # m/s
MAX_W = 0.6  # rad/s
#: what "faster" multiplies the twist by ("slower" divides)
SPEED_FACTOR = 1.25
#: per pose key press
POSE_STEP = 0.005  # m
POSE_STEP_YAW = 0.02  # rad
#: the gaits the number keys choose, in order
GAIT_KEYS = ("tripod", "ripple", "wave")


class Action(enum.Enum):
    """What an operator can ask for."""

    FORWARD = "forward"
    BACKWARD = "backward"
    LEFT = "left"  # sideways, +y
    RIGHT = "right"
    TURN_LEFT = "turn_left"  # counter-clockwise, +wz
    TURN_RIGHT = "turn_right"
    FASTER = "faster"
    SLOWER = "slower"
    STOP = "stop"
    TRIPOD = "tripod"
    RIPPLE = "ripple"
    WAVE = "wave"
    POSE_FORWARD = "pose_forward"  # the standing body, +x
    POSE_BACKWARD = "pose_backward"
    POSE_LEFT = "pose_left"  # +y
    POSE_RIGHT = "pose_right"
    POSE_TURN_LEFT = "pose_turn_left"  # +yaw
    POSE_TURN_RIGHT = "pose_turn_right"
    POSE_HOME = "pose_home"  # back to the nominal stance
    QUIT = "quit"


#: key name (prompt_toolkit's, and the browser's KeyboardEvent.key) -> action
KEYS: dict[str, Action] = {
    "up": Action.FORWARD,
    "down": Action.BACKWARD,
    "left": Action.LEFT,
    "right": Action.RIGHT,
    "a": Action.TURN_LEFT,
    "d": Action.TURN_RIGHT,
    "+": Action.FASTER,
    "-": Action.SLOWER,
    " ": Action.STOP,
    "1": Action.TRIPOD,
    "2": Action.RIPPLE,
    "3": Action.WAVE,
    "i": Action.POSE_FORWARD,
    "k": Action.POSE_BACKWARD,
    "j": Action.POSE_LEFT,
    "l": Action.POSE_RIGHT,
    "u": Action.POSE_TURN_LEFT,
    "o": Action.POSE_TURN_RIGHT,
    "h": Action.POSE_HOME,
    "q": Action.QUIT,
}
#: the browser's names for the arrow keys
BROWSER_KEYS = {"ArrowUp": "up", "ArrowDown": "down", "ArrowLeft": "left", "ArrowRight": "right"}


@dataclass(frozen=True, slots=True)
class Command:
    """What to do on the robot: ``kind`` is "drive" (with ``twist``), "gait" (with ``gait``),
    "pose" (with ``pose``: ``Robot.pose_body``), "stop" or "quit"."""

    kind: str
    twist: Twist = field(default_factory=Twist)
    gait: str = ""
    pose: BodyPose = field(default_factory=BodyPose)


def within(command: Command, old: Twist, steering: Steering,
           limits: Limits) -> tuple[Command, str | None]:
    """A drive command past ``limits`` cut back to the envelope's edge along the key's step
    from ``old`` (:meth:`~hexotica.control.steer.Steering.clamp`), and the limit it met; any
    other command as it is. The terminal's keys and the page's go through it alike."""
    if command.kind != "drive":
        return command, None
    new = command.twist
    tw, limit = steering.clamp(limits, (old.vx, old.vy, old.wz), (new.vx, new.vy, new.wz))
    return (command if limit is None else Command("drive", twist=Twist(*tw))), limit


def _clamp(x: float, limit: float) -> float:
    return max(-limit, min(limit, round(x, 6)))


@dataclass
class Teleop:
    """The operator's current command; :meth:`act` applies one action to it."""

    twist: Twist = field(default_factory=Twist)
    gait: str = "tripod"
    #: where the standing body is posed (``Robot.body_pose``; the nominal stance if None)
    pose: BodyPose | None = None

    def act(self, action: Action) -> Command:
        """Apply ``action``; the command to send to the robot."""
        t = self.twist
        if action is Action.QUIT:
            return Command("quit")
        if action is Action.STOP:
            self.twist = Twist()
            return Command("stop")
        if action.value in GAIT_KEYS:
            self.gait = action.value
            return Command("gait", gait=self.gait)
        if action in _POSE_DELTAS:
            p = self.pose or BodyPose()
            dx, dy, dyaw = _POSE_DELTAS[action]
            p = BodyPose() if action is Action.POSE_HOME else BodyPose(
                round(p.x + dx, 6), round(p.y + dy, 6), 0.0, round(p.yaw + dyaw, 6))
            self.pose = p
            return Command("pose", pose=p)
        if action is Action.FASTER or action is Action.SLOWER:
            k = SPEED_FACTOR if action is Action.FASTER else 1.0 / SPEED_FACTOR
            t = Twist(_clamp(t.vx * k, MAX_V), _clamp(t.vy * k, MAX_V), _clamp(t.wz * k, MAX_W))
        else:
            dvx, dvy, dwz = _DELTAS[action]
            t = replace(t, vx=_clamp(t.vx + dvx, MAX_V), vy=_clamp(t.vy + dvy, MAX_V),
                        wz=_clamp(t.wz + dwz, MAX_W))
        self.twist = t
        return Command("drive", twist=t)

    def key(self, name: str) -> Command | None:
        """The command for key ``name`` (see :data:`KEYS`), or None for a key with no action."""
        action = KEYS.get(BROWSER_KEYS.get(name, name))
        return None if action is None else self.act(action)


_DELTAS = {
    Action.FORWARD: (STEP_V, 0.0, 0.0),
    Action.BACKWARD: (-STEP_V, 0.0, 0.0),
    Action.LEFT: (0.0, STEP_V, 0.0),
    Action.RIGHT: (0.0, -STEP_V, 0.0),
    Action.TURN_LEFT: (0.0, 0.0, STEP_W),
    Action.TURN_RIGHT: (0.0, 0.0, -STEP_W),
}

_POSE_DELTAS = {
    Action.POSE_FORWARD: (POSE_STEP, 0.0, 0.0),
    Action.POSE_BACKWARD: (-POSE_STEP, 0.0, 0.0),
    Action.POSE_LEFT: (0.0, POSE_STEP, 0.0),
    Action.POSE_RIGHT: (0.0, -POSE_STEP, 0.0),
    Action.POSE_TURN_LEFT: (0.0, 0.0, POSE_STEP_YAW),
    Action.POSE_TURN_RIGHT: (0.0, 0.0, -POSE_STEP_YAW),
    Action.POSE_HOME: (0.0, 0.0, 0.0),
}
