"""The Robot's modes, as one table: every (mode, event) pair says what comes next.

Theory of operation
-------------------
Like h11's ``_state.py``: the modes of a :class:`~hexotica.node.robot.Robot` and the events that
move it are enums, and :data:`TABLE` maps *every* pair to the mode that follows, or to a
refusal (:data:`REFUSED`: the call raises at once, the mode is left as it was). Nothing else
changes a robot's mode (:meth:`Modes.on`), so no event can leave it half-moved, and a test
checks that the table is total.

Draining (:attr:`Mode.STOPPING`, :attr:`Mode.CHANGING`, :attr:`Mode.TAKING_OUT`,
:attr:`Mode.FAILING`) is the only mode that waits for the legs: each gait tick brings the feet
toward the ground, and the :attr:`Event.DRAINED` of the tick that finds every foot down ends
it. Every waiter of a stop
waits on a tick, and is released by whatever ends the stop (:class:`StopWaiters`): the robot
standing (they return), a command that walks on instead (:class:`StopOverridden`), a failure
(:class:`RobotFailed`), a halt or the context's exit (:class:`RobotClosed`).
"""

from __future__ import annotations

import asyncio
import enum

from hexotica.errors import HexoticaError


class RobotFailed(HexoticaError):
    """The robot stopped itself: ``__cause__`` says why (a phase timed out, a leg fault...)."""


class RobotClosed(HexoticaError):
    """The robot no longer takes commands: its ``async with`` block has exited, or it was
    halted (:meth:`~hexotica.node.robot.Robot.halt`)."""


class StopOverridden(HexoticaError):
    """A :meth:`~hexotica.node.robot.Robot.stop` under way was overridden by a command that
    walks on (``walk``, a non-zero ``drive``): the robot did not come to stand."""


class RobotBusy(HexoticaError):
    """A call refused in the mode the robot is in (:data:`BUSY` in the table): a walk while the
    body is being posed, a pose while the robot walks. Nothing changed."""


class PoseOverridden(HexoticaError):
    """A :meth:`~hexotica.node.robot.Robot.pose_body` under way was overridden by another pose
    or a stop before the body reached it."""


class Mode(enum.Enum):
    #: every foot on the ground, nothing moving (at the start, and after a stop)
    STANDING = "standing"
    #: the gait steps
    WALKING = "walking"
    #: draining, then STOP_LEG: every foot to the ground, then the robot stands
    STOPPING = "stopping"
    #: draining, then the next gait takes the legs over and walks on
    CHANGING = "changing gait"
    #: draining, then the legs out of service are lifted and the wave walks on without them
    TAKING_OUT = "taking a leg out"
    #: every foot on the ground, the body moving over them to a pose (``pose_body``)
    POSING = "posing"
    #: draining, then STOP_LEG and FAILED: a lost leg left no stable gait, so the robot stops
    #: standing before it fails (every command raises RobotFailed)
    FAILING = "failing"
    #: braked after an error; every command raises RobotFailed
    FAILED = "failed"
    #: braked by :meth:`~hexotica.node.robot.Robot.halt`, or the context has exited: every
    #: command raises RobotClosed
    CLOSED = "closed"


#: the modes in which ticks drain the gait
DRAINING = frozenset({Mode.STOPPING, Mode.CHANGING, Mode.TAKING_OUT, Mode.FAILING})
#: the modes whose legs may still be moving (``Robot.walking``)
MOVING = DRAINING | {Mode.WALKING}


class Event(enum.Enum):
    #: ``walk()``, ``drive()`` with a non-zero twist
    WALK = "walk"
    #: ``stop()``, ``drive(0, 0, 0)``
    STOP = "stop"
    #: ``change_gait()`` (to a gait other than the one selected)
    CHANGE_GAIT = "change_gait"
    #: ``disable_leg()``, or a leg lost during a tick (a FATAL error, a phase timed out)
    TAKE_OUT = "take_out"
    #: a tick found every foot on the ground
    DRAINED = "drained"
    #: a leg lost leaves no statically stable gait: the feet come down, then the robot fails
    LOST = "lost"
    #: an error failed the robot
    FAIL = "fail"
    #: ``halt()``, or the ``async with`` block exited
    CLOSE = "close"
    #: ``pose_body()``
    POSE = "pose"
    #: a posing tick found the body at its pose (or where a stop left it), every foot down
    POSED = "posed"


class _Refused:
    def __repr__(self) -> str:
        return "REFUSED"


#: the call raises at once (RobotFailed in FAILED, RobotClosed in CLOSED)
REFUSED = _Refused()


class _Busy:
    def __repr__(self) -> str:
        return "BUSY"


#: the call raises :class:`RobotBusy` at once: the robot is doing something it must finish
BUSY = _Busy()

S, W, P, C, T, L, F, X, Q = (Mode.STANDING, Mode.WALKING, Mode.STOPPING, Mode.CHANGING,
                             Mode.TAKING_OUT, Mode.FAILING, Mode.FAILED, Mode.CLOSED,
                             Mode.POSING)
E = Event

#: (mode, event) -> the next mode, or REFUSED. A drain overridden by a walk drains on (the feet
#: must be down before a gait takes the legs over) and then walks; a leg taken out while
#: standing is lifted at the next tick and the robot stands (STOPPING); a leg lost that leaves no
#: stable gait fails a standing (or posing) robot at once, a moving one once its feet are down
#: (FAILING). DRAINED outside a drain cannot happen (only a draining tick sends it) and is
#: ignored, as POSED outside a pose. A pose is taken only standing (or posing: it re-aims);
#: while posing, a stop ends the pose where the feet are (then the robot stands), a gait change
#: selects the gait for the next walk, and a walk or a leg taken out is refused (BUSY; a leg
#: lost in a posing tick fails the robot).
TABLE: dict[tuple[Mode, Event], Mode | _Refused | _Busy] = {
    (S, E.WALK): W, (S, E.STOP): S, (S, E.CHANGE_GAIT): S, (S, E.TAKE_OUT): P,
    (S, E.DRAINED): S, (S, E.LOST): F, (S, E.FAIL): F, (S, E.CLOSE): X, (S, E.POSE): Q,
    (S, E.POSED): S,

    (W, E.WALK): W, (W, E.STOP): P, (W, E.CHANGE_GAIT): C, (W, E.TAKE_OUT): T,
    (W, E.DRAINED): W, (W, E.LOST): L, (W, E.FAIL): F,
    (W, E.CLOSE): X, (W, E.POSE): BUSY, (W, E.POSED): W,

    (P, E.WALK): C, (P, E.STOP): P, (P, E.CHANGE_GAIT): P, (P, E.TAKE_OUT): P,
    (P, E.DRAINED): S, (P, E.LOST): L, (P, E.FAIL): F,
    (P, E.CLOSE): X, (P, E.POSE): BUSY, (P, E.POSED): P,

    (C, E.WALK): C, (C, E.STOP): P, (C, E.CHANGE_GAIT): C, (C, E.TAKE_OUT): T,
    (C, E.DRAINED): W, (C, E.LOST): L, (C, E.FAIL): F,
    (C, E.CLOSE): X, (C, E.POSE): BUSY, (C, E.POSED): C,

    (T, E.WALK): T, (T, E.STOP): P, (T, E.CHANGE_GAIT): T, (T, E.TAKE_OUT): T,
    (T, E.DRAINED): W, (T, E.LOST): L, (T, E.FAIL): F,
    (T, E.CLOSE): X, (T, E.POSE): BUSY, (T, E.POSED): T,

    (Q, E.WALK): BUSY, (Q, E.STOP): Q, (Q, E.CHANGE_GAIT): Q, (Q, E.TAKE_OUT): BUSY,
    (Q, E.DRAINED): Q, (Q, E.LOST): F, (Q, E.FAIL): F, (Q, E.CLOSE): X, (Q, E.POSE): Q,
    (Q, E.POSED): S,

    (L, E.WALK): REFUSED, (L, E.STOP): REFUSED, (L, E.CHANGE_GAIT): REFUSED,
    (L, E.TAKE_OUT): REFUSED, (L, E.DRAINED): F, (L, E.LOST): L, (L, E.FAIL): F,
    (L, E.CLOSE): X, (L, E.POSE): REFUSED, (L, E.POSED): L,

    (F, E.WALK): REFUSED, (F, E.STOP): REFUSED, (F, E.CHANGE_GAIT): REFUSED,
    (F, E.TAKE_OUT): REFUSED, (F, E.DRAINED): F, (F, E.LOST): F, (F, E.FAIL): F, (F, E.CLOSE): X,
    (F, E.POSE): REFUSED, (F, E.POSED): F,

    (X, E.WALK): REFUSED, (X, E.STOP): REFUSED, (X, E.CHANGE_GAIT): REFUSED,
    (X, E.TAKE_OUT): REFUSED, (X, E.DRAINED): X, (X, E.LOST): X, (X, E.FAIL): X, (X, E.CLOSE): X,
    (X, E.POSE): REFUSED, (X, E.POSED): X,
}


_BUSY_TEXT = {
    Event.WALK: "walk refused: the body is being posed (pose_body under way); await it, or "
                "stop() first",
    Event.TAKE_OUT: "disable_leg refused: the body is being posed (pose_body under way); "
                    "await it first",
    Event.POSE: "pose_body refused: the robot is {mode}; stop() first (the body is posed "
                "only while it stands)",
}


class StopWaiters:
    """Whoever awaits a stop, any number of tasks: one future per stop under way, released
    with a defined outcome (the module docstring). A waiter that is cancelled leaves the
    others waiting."""

    def __init__(self) -> None:
        self._future: asyncio.Future[None] | None = None

    def __bool__(self) -> bool:
        return self._future is not None

    async def wait(self) -> None:
        if self._future is None:
            self._future = asyncio.get_running_loop().create_future()
            # retrieved here, so that a stop whose waiters were all cancelled logs nothing
            self._future.add_done_callback(lambda f: f.cancelled() or f.exception())
        await asyncio.shield(self._future)

    def release(self, error: BaseException | None = None) -> None:
        """Return every waiter (``error`` None) or raise ``error`` in each."""
        future, self._future = self._future, None
        if future is None or future.done():
            return
        if error is None:
            future.set_result(None)
        else:
            future.set_exception(error)


class Modes:
    """A robot's mode, moved only by :meth:`on` along :data:`TABLE`."""

    def __init__(self) -> None:
        self.mode = Mode.STANDING
        #: the error that failed the robot (the first one), and why in words
        self.failure: HexoticaError | None = None
        self.failure_text = ""
        #: why the robot no longer takes commands, once it does not
        self.closed_text = ""

    def check(self, event: Event) -> Mode:
        """The mode ``event`` would move to; raises RobotFailed or RobotClosed if refused,
        RobotBusy if busy."""
        nxt = TABLE[(self.mode, event)]
        if isinstance(nxt, _Refused):
            raise self.refusal()
        if isinstance(nxt, _Busy):
            raise RobotBusy(_BUSY_TEXT[event].format(mode=self.mode.value))
        return nxt

    def on(self, event: Event) -> Mode:
        """Move along the table (or raise, as :meth:`check`); returns the mode before."""
        before, self.mode = self.mode, self.check(event)
        return before

    def refusal(self) -> HexoticaError:
        """The error a refused call raises in this mode."""
        if self.mode is Mode.CLOSED:
            return RobotClosed(self.closed_text or "the robot is closed")
        err = RobotFailed(f"robot failed: {self.failure_text}")
        err.__cause__ = self.failure
        return err

    def fail(self, exc: HexoticaError, text: str | None = None, *,
             event: Event = Event.FAIL) -> bool:
        """Fail the robot with ``exc`` (``event`` FAIL, or LOST: failing once the feet are
        down) unless it has failed or closed already (the first error is the one kept: an
        error while failing ends the drain, its text the first's). True if this call moved
        the mode."""
        if self.mode is Mode.FAILED or self.mode is Mode.CLOSED:
            return False
        if self.mode is Mode.FAILING:
            if event is Event.LOST:
                return False
            self.on(event)
            return True
        self.failure = exc
        self.failure_text = str(exc) if text is None else text
        self.on(event)
        return True

    def failed(self, text: str) -> None:
        """A failing robot's feet are down and braked: it has failed (``text`` says how)."""
        if self.mode is Mode.FAILING:
            self.failure_text = text
            self.on(Event.DRAINED)

    def close(self, why: str) -> None:
        if self.mode is not Mode.CLOSED:
            self.closed_text = why
        self.on(Event.CLOSE)
