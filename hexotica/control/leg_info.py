"""LEG_INFO.LIB: the master's local view of the remote legs, and the messages it sends them.

Theory of operation
-------------------
The legs run on slave processors; the master keeps, per leg, what the seed's ``leg_info``
kept: which slave and local leg it is, its side (and here its module), and the via point and
speed it was last told to move to. That memory is what makes crash recovery possible: a slave
that restarts has forgotten that it was moving, so :meth:`LegInfo.in_position` (the seed's
``leg_info_chk_pos``) asks for the status and, if the leg reports another via point or is
neither moving nor in position, sends the remembered move again (preceded by the remembered
direction of travel, which a restarted slave has forgotten too).

Everything goes through a :class:`Requester`, the one thing this module knows of the bus
(``hexotica.node.bus_master.BusMaster`` is one; control never imports the app). A requester
returns the reply, a NAK included, and raises :class:`NoAnswer` when a slave does not answer.

What the gaits can act on is typed: every failure is a :class:`LegFault` naming the leg.

- :class:`LegRefused`: the slave answered NAK (``reason``: no such leg, bad value, FATAL
  latched...);
- :class:`LegErrorLatched`: SND_STATUS reports a STOP or FATAL error (the leg has stopped).
  A STOP is cleared by the next move once reported, and reporting is what just happened, so
  ``await leg.resume()`` (or any ``move``) continues; a FATAL one makes the slave NAK motion
  until it restarts (ERR_CTL_LOOP_FAILED is the FATAL a slave latches on every leg when its
  control loop dies: the message says so, naming the slave and leg). WARNINGs do not raise:
  the leg keeps moving; they are kept in :attr:`LegInfo.last_error` and counted;
- :class:`LegUnreachable`: the slave did not answer (the requester's :class:`NoAnswer` is
  its ``__cause__``).
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Iterator, Sequence
from typing import Protocol

from hexotica.control.description import LegId, Module, RobotDescription, Side
from hexotica.control.latch import display
from hexotica.errors import HexoticaError
from hexotica.proto import (
    ALL_LEGS,
    Dirn,
    ErrorRecord,
    Message,
    MoveLeg,
    Nak,
    Quit,
    ReqStatus,
    Severity,
    SndStatus,
    StartLeg,
    StopLeg,
)
from hexotica.proto.replies import acknowledges


class NoAnswer(HexoticaError):
    """A :class:`Requester`'s error for a slave that gave no reply (after its retries)."""


class Requester(Protocol):
    """What the legs need of the bus master."""

    async def request(self, addr: int, message: Message) -> Message:
        """The slave's reply (Ack, Nak or SndStatus); raises :class:`NoAnswer` if none."""
        ...

    async def broadcast(self, message: Message) -> None:
        """Send to every slave; nothing answers."""
        ...


class LegFault(HexoticaError):
    """Something a gait must deal with on one leg (or one slave, ``leg`` None)."""

    def __init__(self, text: str, slave: int, leg: int | None) -> None:
        super().__init__(text)
        self.slave = slave
        self.leg = leg


class LegRefused(LegFault):
    """The slave answered NAK to ``instruction`` for ``reason``."""

    def __init__(self, slave: int, leg: int | None, nak: Nak) -> None:
        self.nak = nak
        self.reason = nak.reason
        self.instruction = nak.instruction
        name = getattr(nak.instruction, "name", str(nak.instruction))
        where = f"slave {slave}" + ("" if leg is None else f" leg {leg}")
        super().__init__(f"{where} refused {name}: {nak.reason.name}", slave, leg)


class LegErrorLatched(LegFault):
    """SND_STATUS reported a STOP or FATAL error latched on the leg; it has stopped."""

    def __init__(self, slave: int, leg: int, error: ErrorRecord) -> None:
        self.error = error
        self.severity = error.severity
        super().__init__(f"slave {slave} leg {leg}: {display(error)}", slave, leg)


class LegUnreachable(LegFault):
    """The slave driving the leg did not answer."""


def _expect_answer(request: Message, reply: Message, slave: int, leg: int | None) -> None:
    """``reply`` must be ``request``'s positive answer (:mod:`hexotica.proto.replies`): a NAK
    raises :class:`LegRefused`, anything else that does not answer it :class:`LegFault`."""
    if isinstance(reply, Nak):
        raise LegRefused(slave, leg, reply)
    if not acknowledges(request, reply):  # a well-behaved Requester never lets this through
        raise LegFault(f"slave {slave}: unexpected reply {reply!r} to {request!r}", slave, leg)


async def _ask(bus: Requester, slave: int, leg: int | None, message: Message) -> Message:
    try:
        return await bus.request(slave, message)
    except NoAnswer as exc:
        # The requester's message usually names the slave already ("slave 2 did not answer
        # ..."): say it once, with the leg, rather than "slave 2: slave 2 did not answer".
        where = f"slave {slave}" + ("" if leg is None else f" leg {leg}")
        text, named = str(exc), f"slave {slave} "
        said = f"{where} {text[len(named):]}" if text.startswith(named) else f"{where}: {text}"
        raise LegUnreachable(said, slave, leg) from exc


class LegMode(enum.Enum):
    """What the master last told a leg to do (:attr:`LegInfo.mode`)."""

    #: stopped, or never commanded: nothing to check or to recover
    IDLE = "idle"
    #: ``move()``: going to one via point (``LegInfo.via_ndx``) and stopping there
    MOVE = "move"
    #: ``start()``: stepping through the via points on its own
    STEP = "step"


class LegInfo:
    """One remote leg as the master sees it (seed ``leg_info``)."""

    def __init__(
        self, bus: Requester, slave: int, leg: int, side: Side, module: Module
    ) -> None:
        """Identify the leg: slave address, local leg number, side, module (seed
        ``leg_info_init``). Nothing is sent."""
        self.bus = bus
        self.slave_num = slave
        self.leg_num = leg
        self.side = side
        self.module = module
        #: the via point and speed last commanded (seed ``via_ndx``, ``speed``); None before
        self.via_ndx: int | None = None
        self.speed = 0
        #: direction of travel last sent to this leg's slave (re-sent on crash recovery)
        self.alpha: float | None = None
        #: what it was last told: MOVE after move(), STEP after start(), IDLE when stopped
        self.mode = LegMode.IDLE
        #: the last status heard, and the last error it carried (WARNINGs included)
        self.last_status: SndStatus | None = None
        self.last_error = ErrorRecord.NONE
        #: times in_position() re-sent a move because the slave had lost it
        self.recoveries = 0
        self.warnings = 0
        # the REQ_STATUS for this leg, made at the first poll (a message is immutable, and a
        # gait polls each leg dozens of times a second)
        self._req_status: ReqStatus | None = None

    @property
    def ident(self) -> LegId:
        return LegId(self.module, self.side)

    def __repr__(self) -> str:
        return (
            f"LegInfo(slave={self.slave_num}, leg={self.leg_num}, "
            f"{self.module.value} {self.side.value}, via={self.via_ndx})"
        )

    async def move(self, via: int, speed: int) -> None:
        """Move the leg to via point ``via`` at ``speed`` mm/s and remember both (seed
        ``leg_info_move``); raises :class:`LegRefused` on NAK."""
        self.via_ndx, self.speed, self.mode = via, speed, LegMode.MOVE
        await self._command(MoveLeg(self.leg_num, via, speed))

    async def start(self, speed: int) -> None:
        """Start stepping through the via points at ``speed`` mm/s (seed ``leg_info_start``)."""
        self.speed, self.mode = speed, LegMode.STEP
        await self._command(StartLeg(self.leg_num, speed))

    async def stop(self) -> None:
        """Stop the leg (seed ``leg_info_stop``)."""
        self.mode = LegMode.IDLE
        await self._command(StopLeg(self.leg_num))

    async def dirn(self, alpha: float) -> None:
        """Set this leg's direction of travel, radians (DIRN for this leg only)."""
        await self._command(Dirn(self.leg_num, alpha))
        self.alpha = alpha

    async def _command(self, message: Message) -> None:
        reply = await _ask(self.bus, self.slave_num, self.leg_num, message)
        _expect_answer(message, reply, self.slave_num, self.leg_num)

    async def status(self) -> SndStatus:
        """The leg's status (seed ``leg_info_rq_stat``): via index, in position, moving and the
        latched error, which this report clears the ``new`` flag of."""
        request = self._req_status
        if request is None or request.leg != self.leg_num:
            request = self._req_status = ReqStatus(self.leg_num)
        reply = await _ask(self.bus, self.slave_num, self.leg_num, request)
        _expect_answer(request, reply, self.slave_num, self.leg_num)
        assert isinstance(reply, SndStatus)  # what acknowledges a REQ_STATUS
        self.last_status = reply
        if reply.error.severity != Severity.NONE:
            self.last_error = reply.error
            if reply.error.severity == Severity.WARNING and reply.error.new:
                self.warnings += 1
        return reply

    async def in_position(self) -> bool:
        """Whether the leg has reached the via point it was last moved to, with crash recovery
        (seed ``leg_info_chk_pos``).

        True when the leg reports the via point it was sent, in position, whatever its move
        flag (the seed's rule: a slave may keep the flag set after arriving). If the reply
        names another via point, or the leg is not moving and not there, the slave has lost
        the move (it restarted, or the move never arrived): the remembered direction (if any)
        and move are sent again and False is returned. After ``start`` (the leg steps on its
        own) True means the leg reports a via point it has reached (it goes on to the next);
        a leg that is not moving is restarted the same way.
        Raises :class:`LegErrorLatched` when a STOP or FATAL error has stopped the leg,
        :class:`LegRefused`/:class:`LegUnreachable` as the requests do.
        """
        if self.mode is LegMode.IDLE or (self.mode is LegMode.MOVE and self.via_ndx is None):
            raise LegFault(
                f"slave {self.slave_num} leg {self.leg_num}: chk_pos without a move",
                self.slave_num,
                self.leg_num,
            )
        st = await self.status()
        if st.error.severity >= Severity.STOP:
            raise LegErrorLatched(self.slave_num, self.leg_num, st.error)
        if self.mode is LegMode.STEP:
            if not st.moving:
                await self._recover()
                return False
            return st.in_pos
        if st.via == self.via_ndx and st.in_pos:
            return True
        if st.via == self.via_ndx and st.moving:
            return False  # on its way
        await self._recover()
        return False

    async def resume(self) -> None:
        """Send the remembered command again (after a reported STOP error, which it clears)."""
        await self._recover(count=False)

    async def _recover(self, *, count: bool = True) -> None:
        if count:
            self.recoveries += 1
        if self.alpha is not None:
            await self.dirn(self.alpha)
        if self.mode is LegMode.STEP:
            await self.start(self.speed)
        elif self.via_ndx is not None:
            await self.move(self.via_ndx, self.speed)


async def leg_info_dirn(bus: Requester, slave: int, alpha: float) -> None:
    """Set the direction of travel of every leg of ``slave`` (seed ``leg_info_dirn``): DIRN for
    ALL_LEGS, acknowledged. :meth:`RemoteLegs.dirn` also remembers it for crash recovery."""
    request = Dirn(ALL_LEGS, alpha)
    _expect_answer(request, await _ask(bus, slave, None, request), slave, None)


async def leg_info_quit(bus: Requester, slave: int) -> None:
    """Ask ``slave`` to quit (seed ``leg_info_quit``): QUIT, acknowledged."""
    request = Quit()
    _expect_answer(request, await _ask(bus, slave, None, request), slave, None)


class RemoteLegs(Sequence[LegInfo]):
    """The robot's six legs as the master sees them, built from the description's topology.

    A sequence of :class:`LegInfo` in topology order, with lookup by (module, side) and the
    per-slave messages (direction, stop, quit) over every slave.
    """

    def __init__(self, bus: Requester, desc: RobotDescription) -> None:
        self.bus = bus
        self.legs = [
            LegInfo(bus, spec.address, i, ident.side, ident.module)
            for spec in desc.slaves
            for i, ident in enumerate(spec.legs)
        ]
        self.slaves = [spec.address for spec in desc.slaves]
        self._by_id = {leg.ident: leg for leg in self.legs}

    def __len__(self) -> int:
        return len(self.legs)

    def __getitem__(self, i: int) -> LegInfo:  # type: ignore[override]
        return self.legs[i]

    def __iter__(self) -> Iterator[LegInfo]:
        return iter(self.legs)

    def get(self, module: Module, side: Side) -> LegInfo:
        """The leg at (module, side)."""
        return self._by_id[LegId(module, side)]

    def of_slave(self, slave: int) -> list[LegInfo]:
        return [leg for leg in self.legs if leg.slave_num == slave]

    async def dirn(self, alpha: float) -> None:
        """DIRN to every slave, acknowledged, remembered on every leg for crash recovery."""
        for slave in self.slaves:
            await leg_info_dirn(self.bus, slave, alpha)
            for leg in self.of_slave(slave):
                leg.alpha = alpha

    async def stop_all(self) -> None:
        """Broadcast STOP_LEG for every leg (unacknowledged: it must work when a slave is
        down, and reaches them all at once)."""
        await self.bus.broadcast(StopLeg(ALL_LEGS))
        for leg in self.legs:
            leg.mode = LegMode.IDLE

    async def quit_all(self, *, broadcast: bool = True) -> None:
        """QUIT every slave: one broadcast, or a QUIT to each, acknowledged."""
        if broadcast:
            await self.bus.broadcast(Quit())
        else:
            for slave in self.slaves:
                await leg_info_quit(self.bus, slave)


async def survey(legs: Iterable[LegInfo]) -> list[SndStatus]:
    """Every leg's status, in order; raises the first :class:`LegFault` (a NAK NO_SUCH_LEG
    means the slave drives fewer legs than the description says)."""
    return [await leg.status() for leg in legs]


__all__ = [
    "LegErrorLatched",
    "LegFault",
    "LegInfo",
    "LegMode",
    "LegRefused",
    "LegUnreachable",
    "NoAnswer",
    "RemoteLegs",
    "Requester",
    "leg_info_dirn",
    "leg_info_quit",
    "survey",
]
