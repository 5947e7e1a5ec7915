"""The slave node: a leg controller serving PROTOCOL.md (sections 2-4) on any byte stream.

Theory of operation
-------------------
One coroutine reads the stream and feeds a sans-IO :class:`~hexotica.proto.Decoder`; the legs
run beside it on their own fixed-rate tasks (:class:`~hexotica.control.handlers.LegHandlers`).
For each decoded frame, in order:

- a reply (RSP set: another slave talking, or our own echo) is not for us: ignored;
- a broadcast (BCAST) is executed if it is one of PROTOCOL.md's three (STOP_LEG and DIRN for
  every leg, QUIT) and never answered; anything else broadcast is ignored;
- a unicast request for another address is ignored;
- a unicast request for us is answered after the turnaround: ACK, NAK or SND_STATUS.

Framing failures never reach this module (the decoder drops and counts them), so silence for
anything malformed is the decoder's; requests that frame correctly but carry no valid message
arrive as ``Invalid`` and are answered with that NAK.

Exactly once: the node keeps its last (seq, request, reply). A request with the same seq and
the same message is a retry of a request whose reply was lost: the cached reply is sent again
and nothing is executed. Any other request replaces the cache (even a NAKed one, so that a
retried bad request gets the same NAK).

Turnaround: PROTOCOL.md asks the slave to let the line settle after the last request byte
before driving it. The node notes when the chunk holding the frame's end arrived (the stream's
``rx_time`` if it keeps one, as the simulated bus's drops do: the line time of the last stop
bit; otherwise the loop time at which the read returned) and sends the reply no earlier than
that plus ``turnaround`` (an absolute deadline on the loop's clock).

Supervision: :meth:`SlaveNode.serve` runs the legs' ticks (:meth:`LegHandlers.run
<hexotica.control.handlers.LegHandlers.run>`) and the reader in one :class:`asyncio.TaskGroup`.
A reader that fails (the stream broke) fails the node: ``serve`` raises. A control loop that
fails must not look healthy, and must not go silent either (the master would take a dead loop
for a cable fault, and its crash recovery would restart the same bug): the node latches
ERR_CTL_LOOP_FAILED, FATAL, on every leg (the legs are braked by then), keeps the error in
:attr:`SlaveNode.failure`, and goes on answering. SND_STATUS reports the FATAL error, motion
commands get NAK 4, and when the master QUITs, ``serve`` raises :class:`SlaveFailed` (its
``__cause__`` the loop's error): the node ends failed, after the master was told.

On a simulated bus drop (a stream with ``set_receiver`` and ``send``, see
:class:`~hexotica.devices.simbus.Drop`) the reader is driven by callbacks instead of a reading
loop: each delivery is decoded at the instant it arrives and each reply is a timer at its
turnaround deadline (no task wake-up, ``Event`` or ``sleep`` per frame). The order is the
loop's: frames are handled one after the other, and a frame that arrives while a reply waits
for its turnaround is handled after that reply has gone out; what is answered, and when, is the
same to the bit. Set :attr:`SlaveNode.callback_reads` False to read a drop in the loop anyway.

Ours, where PROTOCOL.md is silent: a request for every leg (leg 0xFF) is refused as a whole
with NAK 4 if any of its legs has a FATAL error latched (nothing is executed); STOP_LEG, DIRN
and REQ_STATUS are served whatever is latched (stopping is always allowed; status is how the
master learns of the error); a MOVE_LEG or START_LEG on a leg whose STOP the master has not
read yet is ACKed but the leg stays stopped (the ACK says the command arrived; SND_STATUS says
it is not moving, which is what the seed's ``leg_info_chk_pos`` checks, and its retry then
clears the STOP and moves).
"""

from __future__ import annotations

import asyncio
import math
from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from hexotica.control import description
from hexotica.control.description import LegId, RobotDescription
from hexotica.control.handlers import LegHandlers
from hexotica.control.latch import NO_JOINT
from hexotica.control.leg import Leg
from hexotica.control.simulated import simulated_backend
from hexotica.devices import Backend, ByteStream, LinkClosed, SimJoint
from hexotica.devices.streams import CallbackStream, StampedStream
from hexotica.errors import HexoticaError
from hexotica.proto import (
    ALL_LEGS,
    Decoder,
    Dirn,
    ErrorCode,
    Frame,
    Instruction,
    Invalid,
    Message,
    MoveLeg,
    Nak,
    NakReason,
    Quit,
    ReqStatus,
    Severity,
    SndStatus,
    StartLeg,
    StopLeg,
    encode,
)
from hexotica.proto.replies import ACKS

#: at most this many distinct SND_STATUS messages are kept per node (then the cache starts over)
STATUS_CACHE = 1024


class SlaveFailed(HexoticaError):
    """The slave's control loop died while it served; raised by :meth:`SlaveNode.serve` at
    QUIT, with the loop's error as ``__cause__`` (and in ``error``)."""

    def __init__(self, address: int, error: BaseException) -> None:
        self.address = address
        self.error = error
        super().__init__(f"slave {address}: control loop failed: {describe(error)}")


def describe(error: BaseException) -> str:
    """One line for an error, looking inside a TaskGroup's exception groups."""
    while isinstance(error, BaseExceptionGroup) and error.exceptions:
        error = error.exceptions[0]
    text = str(error)
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


@dataclass
class SlaveStats:
    """What the node has seen and done."""

    requests: int = 0  # unicast requests for us, retries included
    executed: int = 0
    retries: int = 0  # duplicates answered from the cache
    naks: int = 0
    broadcasts: int = 0  # broadcasts executed
    ignored: int = 0  # frames for others, replies, broadcasts not allowed
    #: unicast requests executed (answered ACK or SND_STATUS, not from the cache), by (seq,
    #: request): the slave's half of the exactly-once check (hexotica.node.soak)
    executions: Counter[tuple[int, Message]] = field(default_factory=Counter, repr=False)


class SlaveNode:
    """Serve ``legs`` at ``address`` on ``stream`` until QUIT (see the module docstring)."""

    #: serve a stream that offers ``set_receiver`` with callbacks (see the module docstring)
    callback_reads = True

    def __init__(
        self,
        stream: ByteStream,
        address: int,
        legs: Sequence[Leg],
        handlers: LegHandlers,
        *,
        turnaround: float = 1e-3,
    ) -> None:
        if not 1 <= address <= 255:
            raise ValueError(f"a slave address is 1..255, got {address}")
        if not 0 <= turnaround < math.inf:
            raise ValueError(f"turnaround must be finite and >= 0, got {turnaround}")
        self.stream = stream
        #: the stream, if it stamps its arrivals (:class:`~hexotica.devices.StampedStream`)
        self._stamped: StampedStream | None = stream if isinstance(stream, StampedStream) else None
        self.address = address
        self.legs = list(legs)
        self.handlers = handlers
        self.turnaround = turnaround
        self.decoder = Decoder()
        self.stats = SlaveStats()
        self.quit = asyncio.Event()
        #: the control loop's error, once it has died (the legs are FATAL from then on)
        self.failure: BaseException | None = None
        self._cache: tuple[int, Message, Message] | None = None
        # the callback engine's state (see _serve_callbacks)
        self._queue: deque[tuple[Frame, float]] = deque()
        self._served: asyncio.Future[None] | None = None
        self._reply_timer: asyncio.TimerHandle | None = None
        self._send: Callable[[bytes], None] = self._not_serving
        #: the SND_STATUS messages made so far, by what they say (see _status)
        self._statuses: dict[tuple[int, int, bool, bool, tuple[int, ...]], SndStatus] = {}

    async def serve(self) -> None:
        """Run the legs and answer requests until QUIT; then stop the legs and return.

        The stream is left open (its owner closes it). Cancellation stops the legs too; so does
        an error reading the stream, which ``serve`` raises (in an ExceptionGroup). If the
        control loop died meanwhile, the legs are FATAL and braked, the node answers on, and
        ``serve`` raises :class:`SlaveFailed` at QUIT (module docstring).
        """
        try:
            async with asyncio.TaskGroup() as group:
                group.create_task(self._run_legs(), name=f"slave {self.address} legs")
                group.create_task(self._answer(), name=f"slave {self.address} reader")
        finally:
            self.handlers.brake()
        if self.failure is not None:
            raise SlaveFailed(self.address, self.failure) from self.failure

    async def _answer(self) -> None:
        try:
            stream = self.stream
            if self.callback_reads and isinstance(stream, CallbackStream):
                await self._serve_callbacks(stream.set_receiver, stream.send)
                return
            while not self.quit.is_set():
                data = await self.stream.read()
                arrived = self._arrival_time()
                for frame in self.decoder.feed(data):
                    await self._handle(frame, arrived)
                    if self.quit.is_set():
                        break
        finally:
            self.handlers.halt()

    async def _run_legs(self) -> None:
        try:
            await self.handlers.run()
        except Exception as exc:  # any error of the loop is latched, never lost
            self.fail(exc)

    def fail(self, error: BaseException) -> None:
        """Mark the node's control loop dead: brake every leg and latch ERR_CTL_LOOP_FAILED
        (FATAL) on each, so that SND_STATUS reports it and motion is refused."""
        if self.failure is None:
            self.failure = error
        for leg in self.legs:
            leg.stop()
            leg.errors.notify(ErrorCode.CTL_LOOP_FAILED, leg.number, NO_JOINT, Severity.FATAL)

    async def _handle(self, frame: Frame, arrived: float) -> None:
        reply = self._reply_to(frame)
        if reply is None:
            return
        await self._sleep_until(arrived + self.turnaround)
        await self.stream.write(self._reply_bytes(frame, reply))

    # -- the callback engine (a simulated bus drop) ----------------------------------------

    async def _serve_callbacks(
        self,
        set_receiver: Callable[[Callable[[bytes], None] | None, Callable[[], None] | None],
                               None],
        send: Callable[[bytes], None],
    ) -> None:
        loop = asyncio.get_running_loop()
        self._served = served = loop.create_future()
        self._queue.clear()
        self._send = send
        if self.quit.is_set():
            return
        set_receiver(self._on_data, self._on_close)
        try:
            await served
        finally:
            set_receiver(None, None)
            if self._reply_timer is not None:
                self._reply_timer.cancel()
                self._reply_timer = None
            self._served = None

    def _not_serving(self, data: bytes) -> None:
        raise RuntimeError("the callback engine is not serving")

    def _on_data(self, data: bytes) -> None:
        try:
            arrived = self._arrival_time()
            for frame in self.decoder.feed(data):
                self._queue.append((frame, arrived))
            self._pump()
        except Exception as exc:  # a crash ends the reader, as it would end the loop
            self._finish(exc)

    def _on_close(self) -> None:
        self._finish(LinkClosed("link closed"))

    def _pump(self) -> None:
        """Handle queued frames in order until one needs a reply (sent at its deadline)."""
        queue = self._queue
        while queue and self._reply_timer is None and self._served is not None:
            frame, arrived = queue.popleft()
            reply = self._reply_to(frame)
            if reply is not None:
                loop = asyncio.get_running_loop()
                self._reply_timer = loop.call_at(arrived + self.turnaround, self._send_reply,
                                                 frame, reply)
            elif self.quit.is_set():
                self._finish(None)

    def _send_reply(self, frame: Frame, reply: Message) -> None:
        self._reply_timer = None
        try:
            self._send(self._reply_bytes(frame, reply))
        except Exception as exc:
            self._finish(exc)
            return
        if self.quit.is_set():
            self._finish(None)
        else:
            self._pump()

    def _finish(self, exc: BaseException | None) -> None:
        served = self._served
        if served is not None and not served.done():
            if exc is None:
                served.set_result(None)
            else:
                served.set_exception(exc)
        self._served = None
        self._queue.clear()

    # -- what a frame asks for -------------------------------------------------------------

    def _reply_bytes(self, frame: Frame, reply: Message) -> bytes:
        return encode(Frame(addr=self.address, seq=frame.seq, message=reply, reply=True))

    def _reply_to(self, frame: Frame) -> Message | None:
        """Carry out one frame; the reply to send after the turnaround, or None."""
        if frame.reply:
            self.stats.ignored += 1
            return None
        if frame.broadcast:
            self._broadcast(frame.message)
            return None
        if frame.addr != self.address:
            self.stats.ignored += 1
            return None
        self.stats.requests += 1
        cache = self._cache
        if cache is not None and cache[0] == frame.seq and cache[1] == frame.message:
            self.stats.retries += 1
            reply = cache[2]
        else:
            reply = self.execute(frame.message)
            self._cache = (frame.seq, frame.message, reply)
            if not isinstance(reply, Nak):
                self.stats.executions[frame.seq, frame.message] += 1
        if isinstance(reply, Nak):
            self.stats.naks += 1
        return reply

    def _broadcast(self, message: Message) -> None:
        if isinstance(message, StopLeg) and message.leg == ALL_LEGS:
            for leg in self.legs:
                leg.stop()
        elif isinstance(message, Dirn) and message.leg == ALL_LEGS:
            for leg in self.legs:
                leg.adjust_via_points(message.alpha)
        elif isinstance(message, Quit):
            self.quit.set()
        else:
            self.stats.ignored += 1
            return
        self.stats.broadcasts += 1

    def execute(self, message: Message) -> Message:
        """Carry out one unicast request; the reply to send (ACK, NAK or SND_STATUS)."""
        if isinstance(message, Invalid):
            return message.nak()
        if isinstance(message, Quit):
            self.quit.set()
            self.stats.executed += 1
            return ACKS[Instruction.QUIT]
        if not isinstance(message, MoveLeg | StartLeg | StopLeg | ReqStatus | Dirn):
            # A reply's message sent as a request (SND_STATUS, ACK, NAK): not a slave's to do.
            return Nak(int(message.instruction), NakReason.UNKNOWN_INSTRUCTION)
        instr = int(message.instruction)
        if message.leg == ALL_LEGS:
            legs = self.legs
        elif message.leg < len(self.legs):
            legs = [self.legs[message.leg]]
        else:
            return Nak(instr, NakReason.NO_SUCH_LEG)
        if isinstance(message, ReqStatus):
            return self._status(message.leg, legs[0])
        if isinstance(message, MoveLeg | StartLeg) and any(leg.errors.fatal for leg in legs):
            return Nak(instr, NakReason.FATAL_LATCHED)
        for leg in legs:
            if isinstance(message, StopLeg):
                leg.stop()
            elif isinstance(message, Dirn):
                leg.adjust_via_points(message.alpha)
            elif leg.errors.motion_command():
                if isinstance(message, MoveLeg):
                    leg.step_flag = False
                    leg.start_move(message.via, message.speed)
                else:
                    leg.start_stepping(message.speed)
        self.stats.executed += 1
        return ACKS[message.instruction]

    def _status(self, number: int, leg: Leg) -> SndStatus:
        """SND_STATUS for ``leg``: one immutable message per distinct report, kept (a status
        is asked for dozens of times a second and mostly says the same thing)."""
        error = leg.errors.report()
        key = (number, leg.via_ndx, leg.in_pos, leg.moving, error._wire)
        status = self._statuses.get(key)
        if status is None:
            status = SndStatus(leg=number, via=leg.via_ndx, in_pos=leg.in_pos,
                               moving=leg.moving, error=error)
            if len(self._statuses) >= STATUS_CACHE:
                self._statuses.clear()
            self._statuses[key] = status
        return status

    def status_line(self) -> str:
        """One short line on what the node has served and what each leg is doing."""
        st = self.stats
        legs = " | ".join(
            f"L{leg.number} via {leg.via_ndx} "
            + ("moving" if leg.moving else "in pos" if leg.in_pos else "stopped")
            + ("" if leg.errors.severity == 0 else f" {leg.errors.severity.name}")
            for leg in self.legs
        )
        return (
            f"slave {self.address}: {st.requests} req, {st.retries} retries, {st.naks} NAK, "
            f"{st.broadcasts} bcast | {legs}"
        )

    def _arrival_time(self) -> float:
        now = asyncio.get_running_loop().time()
        stamped = self._stamped
        if stamped is None:
            return now
        stamp = stamped.rx_time
        if isinstance(stamp, float) and math.isfinite(stamp) and stamp <= now:
            return stamp
        return now

    async def _sleep_until(self, deadline: float) -> None:
        loop = asyncio.get_running_loop()
        delay = deadline - loop.time()
        if delay > 0 and math.isfinite(delay):
            await asyncio.sleep(delay)


def simulated_slave(
    stream: ByteStream,
    desc: RobotDescription,
    address: int,
    legs: int | None = None,
    *,
    seed: int = 0,
    baud: int | None = None,
) -> tuple[SlaveNode, list[list[SimJoint]]]:
    """A slave at ``address`` on simulated joints, per ``desc``; call inside the running loop.

    ``legs`` overrides how many legs it drives (default: its entry in the topology); ``baud``
    is the line's rate when not the description's (the turnaround counts characters at it).
    Returns the node (not yet serving) and its joints, by leg, for fault injection.
    """
    loop = asyncio.get_running_loop()
    ids = description.leg_ids_for(desc, address, legs)
    backend, joints = simulated_backend(desc, len(ids), loop.time, seed, address)
    return slave_on(stream, desc, address, ids, backend, baud=baud), joints


def slave_on(stream: ByteStream, desc: RobotDescription, address: int, ids: Sequence[LegId],
             backend: Backend, *, baud: int | None = None) -> SlaveNode:
    """A slave at ``address`` driving legs ``ids`` (local leg ``i`` on chip select ``i``) over
    ``backend``'s cards: the kinematic joints of :func:`simulated_slave`, or any other plant
    (the MuJoCo joints of :mod:`hexotica.node.physics`); call inside the running loop."""
    clock = asyncio.get_running_loop().time
    leg_objs = [Leg(i, ident, desc, backend, clock) for i, ident in enumerate(ids)]
    handlers = LegHandlers(leg_objs, desc.control.trajectory_hz, desc.control.pd_hz)
    turnaround = desc.turnaround_s(baud or desc.baud)
    return SlaveNode(stream, address, leg_objs, handlers, turnaround=turnaround)
