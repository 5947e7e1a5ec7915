"""The bus master: PROTOCOL.md section 3 (transactions) over any byte stream.

Theory of operation
-------------------
One request is outstanding at a time (an ``asyncio.Lock``): on a half-duplex line a second
request would collide with the first one's reply. A reader task feeds every byte that arrives
to a sans-IO :class:`~hexotica.proto.Decoder` and hands a reply to the request in flight only
if it carries RSP and the request's ``addr`` and ``seq``. Everything else is counted and
dropped: frames without RSP (our own echo on a two-wire adapter, another master), replies for
another transaction (a late answer to an earlier attempt that already gave up, a confused
slave), and whatever the decoder could not frame.

Reply deadline, absolute on the loop's monotonic clock, fixed when the request is written
(:class:`~hexotica.proto.wire.LineTiming`, the one home of the formula)::

    deadline = t_write + wire(request) + turnaround + wire(SND_STATUS) + margin
    wire(n bytes) = n * bits_per_byte / baud              (8N1: 10 bits a byte)

SND_STATUS (19 bytes on the wire) is the longest reply, so the deadline does not depend on what
the slave answers. Bytes that arrive never move it: garbage on the line cannot keep a dead
slave's transaction alive. ``turnaround`` defaults to PROTOCOL.md's max(1 ms, 3.5 character
times); ``margin`` covers what the wire formula cannot see (a USB adapter's latency timer, the
slave's and our own scheduling). The policy (line timing, margin, retries, give-up silence) is
a :class:`BusPolicy`, built from the robot description with overrides
(:meth:`BusPolicy.from_description`). Which reply answers which request is
:mod:`hexotica.proto.replies`'s.

On a missed deadline the same frame (same seq) is sent again, after a quiet gap: at least
``wire(SND_STATUS)`` after the deadline (a late reply that had started by the deadline has
finished), and at least ``turnaround`` after the last byte heard, but never more than
``2 * (wire(SND_STATUS) + turnaround)`` after the deadline (a babbling line must not stall us).
Before the retry the master listens, where the stream can tell (``line_busy_until``: a
simulated drop's carrier sense): while a burst is on the line (a reply later than the margin
that began during the gap) it waits for its end and a turnaround, so the late reply is received,
not talked over. The first burst heard is waited for whatever the loop's lateness, later ones
only within ``wire(SND_STATUS) + turnaround`` of the moment the retry was due (a line that
keeps babbling is noise, and the retry goes out). It also lets ``LISTEN_TURNS`` turns of the
loop pass first: a slave on the same loop (the simulation), woken as late as we were, sends its
reply in them.
A slave that missed the first copy executes the retry; one whose reply was lost answers it from
its seq cache without executing again. A late reply to an earlier attempt of the same
transaction has the same seq and is accepted: it is the same answer.

Giving up: a slave is given up only when it has been *silent* for ``give_up`` seconds (no valid
reply from it at all: its silence starts at the first copy of a request that is still
unanswered, and ends with any reply accepted from it), and at least ``retries`` retries of the
request have been sent. Until then the same frame keeps being retried, so a noisy line that loses
most frames costs time, not the walk. A slave that is really gone is given up at the first missed
deadline after ``give_up`` seconds of silence: within ``give_up`` plus one transaction.
``give_up=0`` is the old policy, "give up after one request's ``1 + retries`` attempts".

Given up, :class:`SlaveUnreachable` is raised and the slave is *marked unreachable*: its silence
goes on, so later requests to it make a single attempt (no retries) until it answers, and a dead
slave costs one deadline (and the quiet gap after it) per request; the first reply it gives (to
any request, :meth:`BusMaster.probe` included) clears the mark. A reply to the last copy may have
begun by its deadline, so the next request or broadcast, to any slave, first waits the quiet gap
a retry would have (or for that reply, then a turnaround).

The line is held (an ``asyncio.Lock``) for one *attempt* at a time, not for a whole transaction:
between two copies of a request to a slave that does not answer, other tasks' requests to other
slaves go on. Requests to one slave are serialised by a lock of their own, held for the whole
transaction: a second request to the same slave between two copies would replace the slave's
seq cache, and the retry would then be executed twice.

:meth:`BusMaster.emergency_stop` broadcasts STOP_LEG for every leg several times at once,
without waiting for the line: the transaction in flight (and every one started before it) ends
with :class:`EmergencyStopped`, and no copy of it is sent any more. Its time is bounded whatever
the margin.

Sequence numbers are kept per slave, so the next request to a slave always differs in seq from
the last one it cached (a global counter would repeat a slave's cached seq after 256 requests
to others, and a repeated identical request would then be answered from the cache, unexecuted).
They start at a random value unless ``seq_start`` is given, so a restarted master does not
repeat the last request a still-running slave cached.

Broadcasts (STOP_LEG and DIRN for every leg, QUIT) get no reply: the master waits out their
wire time plus a turnaround before the next request, so it cannot collide with them.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import random
from array import array
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from types import TracebackType

import numpy as np

from hexotica.control.description import RobotDescription
from hexotica.control.leg_info import NoAnswer
from hexotica.devices import ByteStream, LinkClosed
from hexotica.devices.streams import CallbackStream
from hexotica.errors import HexoticaError
from hexotica.node.telemetry import Transaction
from hexotica.proto import (
    ALL_LEGS,
    Decoder,
    Frame,
    Invalid,
    Message,
    RemoteProtocolError,
    ReqStatus,
    StopLeg,
    encode,
)
from hexotica.proto.replies import acknowledges, answers
from hexotica.proto.wire import BITS_PER_BYTE, DEFAULT_GIVE_UP, LineTiming
from hexotica.runtime.stats import percentile

#: default allowance for what the wire formula does not see (USB latency timer: FTDI's is 16 ms)
DEFAULT_MARGIN = 0.020
#: retries after the first attempt (PROTOCOL.md section 3)
DEFAULT_RETRIES = 3
#: round trips kept for the percentiles
RTT_WINDOW = 4096
#: copies of STOP_LEG that :meth:`BusMaster.emergency_stop` broadcasts (nothing acknowledges it,
#: and one frame of 11 bytes is lost to a bit error rate of 3e-3 about one time in four)
EMERGENCY_COPIES = 5
#: loop turns a master lets pass before a retry on a line it can listen to (see _quiet_gap)
LISTEN_TURNS = 3
#: what :meth:`BusMaster.emergency_stop` allows, beyond the copies' own line time, for the
#: stream's writes (a serial port's drain) before it returns anyway
EMERGENCY_WRITE_ALLOWANCE = 0.050


class SlaveUnreachable(NoAnswer):
    """A slave gave no reply to ``attempts`` copies of a request during ``silent`` seconds of
    silence (see the module docstring)."""

    def __init__(
        self, address: int, attempts: int, message: Message, silent: float = math.nan
    ) -> None:
        self.address = address
        self.attempts = attempts
        self.message = message
        self.silent = silent
        what = type(message).__name__
        during = "" if math.isnan(silent) else f" in {silent:.3f} s of silence"
        super().__init__(
            f"slave {address} did not answer {what} ({attempts} attempt"
            f"{'' if attempts == 1 else 's'}){during}; marked unreachable"
        )


class EmergencyStopped(HexoticaError):
    """The request was under way when :meth:`BusMaster.emergency_stop` was called."""


@dataclass
class SlaveCounts:
    """Per-slave counters."""

    requests: int = 0  # transactions (not attempts)
    replies: int = 0
    retries: int = 0
    timeouts: int = 0  # attempts whose deadline passed
    naks: int = 0
    unreachable: int = 0  # transactions that ended in SlaveUnreachable
    #: the longest silence (first unanswered copy to the reply) that ended in a reply, s
    longest_silence: float = 0.0


@dataclass
class MasterStats:
    """What the master has done and heard; round trips in seconds of the loop's clock."""

    requests: int = 0
    replies: int = 0
    retries: int = 0
    timeouts: int = 0
    unreachable: int = 0
    naks: int = 0
    broadcasts: int = 0
    #: frames without RSP (our echo among them), and replies that were not for the request
    #: in flight (wrong addr or seq, or heard while nothing was in flight)
    not_replies: int = 0
    stray_replies: int = 0
    #: replies for the request in flight whose payload was no valid message (kept waiting)
    invalid_replies: int = 0
    #: transactions answered by a late reply to an earlier copy after a retry was sent: the
    #: next frame waited for the retry's answer too
    duplicates_expected: int = 0
    #: STOP_LEG copies broadcast by :meth:`BusMaster.emergency_stop`
    emergency_copies: int = 0
    per_slave: dict[int, SlaveCounts] = field(default_factory=dict)
    #: for the exactly-once check: transactions whose first copy was written, and those that
    #: the slave acknowledged (ACK, or SND_STATUS for REQ_STATUS; a NAK is no acknowledgement),
    #: counted by (addr, seq, request)
    sent: Counter[tuple[int, int, Message]] = field(default_factory=Counter, repr=False)
    acknowledged: Counter[tuple[int, int, Message]] = field(default_factory=Counter, repr=False)
    _rtt: array[float] = field(default_factory=lambda: array("d"), repr=False)

    def slave(self, addr: int) -> SlaveCounts:
        return self.per_slave.setdefault(addr, SlaveCounts())

    def record_rtt(self, seconds: float) -> None:
        if len(self._rtt) >= RTT_WINDOW:
            del self._rtt[: RTT_WINDOW // 2]
        self._rtt.append(seconds)

    def rtt(self, q: float) -> float:
        """The ``q``-th percentile (0..100) of the last round trips (write to reply), or nan.

        A round trip is timed from the transaction's first write, so retried ones count with
        their retries.
        """
        return percentile(np.frombuffer(self._rtt, dtype=np.float64), q)

    def summary(self) -> dict[str, float | int]:
        return {
            "requests": self.requests,
            "replies": self.replies,
            "retries": self.retries,
            "timeouts": self.timeouts,
            "unreachable": self.unreachable,
            "naks": self.naks,
            "broadcasts": self.broadcasts,
            "not_replies": self.not_replies,
            "stray_replies": self.stray_replies,
            "emergency_copies": self.emergency_copies,
            "longest_silence_s": max(
                (c.longest_silence for c in self.per_slave.values()), default=0.0
            ),
            "rtt_p50_s": self.rtt(50),
            "rtt_p99_s": self.rtt(99),
            "rtt_max_s": self.rtt(100),
        }


@dataclass(frozen=True)
class BusPolicy:
    """How the master runs the line: its :class:`~hexotica.proto.wire.LineTiming`, the reply
    ``margin`` (s) beyond the wire formula, the ``retries`` after a first attempt, and the
    ``give_up`` silence (s; 0: after one request's ``1 + retries`` attempts). See the module
    docstring. Raises ValueError for a negative or non-finite value (a NaN margin made a
    deadline that never came)."""

    timing: LineTiming
    margin: float = DEFAULT_MARGIN
    retries: int = DEFAULT_RETRIES
    give_up: float = DEFAULT_GIVE_UP

    def __post_init__(self) -> None:
        if self.retries < 0:
            raise ValueError(f"retries must not be negative, got {self.retries}")
        for name in ("margin", "give_up"):
            value = getattr(self, name)
            # NaN passes no comparison, so ask for what is allowed: a finite allowance
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")

    @classmethod
    def from_description(
        cls,
        desc: RobotDescription,
        *,
        baud: int | None = None,
        margin: float | None = None,
        retries: int | None = None,
        give_up: float | None = None,
    ) -> BusPolicy:
        """The policy for the robot described by ``desc``: its baud (or ``baud``), the
        turnaround it sets at that baud, its ``bus.give_up``; the margin and retries are the
        module's defaults. Each keyword that is not None overrides its value."""
        rate = desc.baud if baud is None else baud
        return cls(LineTiming(rate, desc.turnaround_s(rate)),
                   margin=DEFAULT_MARGIN if margin is None else margin,
                   retries=DEFAULT_RETRIES if retries is None else retries,
                   give_up=desc.give_up if give_up is None else give_up)

    def master(self, stream: ByteStream, *, seq_start: int | None = None) -> BusMaster:
        """A :class:`BusMaster` on ``stream`` that runs this policy."""
        t = self.timing
        return BusMaster(stream, baud=t.baud, turnaround=t.turnaround, margin=self.margin,
                         retries=self.retries, give_up=self.give_up, seq_start=seq_start,
                         bits_per_byte=t.bits_per_byte)


class _Attempts:
    """One transaction's own account, kept as it runs: when it was asked for, when its first
    copy went out, how many copies were written, and the round trip once answered."""

    __slots__ = ("asked", "copies", "first", "rtt")

    def __init__(self, asked: float) -> None:
        self.asked = asked
        self.first = math.nan
        self.copies = 0
        self.rtt = math.nan


#: what :meth:`BusMaster.add_listener` calls with each transaction
TransactionListener = Callable[[Transaction], None]


class _InFlight:
    __slots__ = ("addr", "future", "seq")

    def __init__(self, addr: int, seq: int, future: asyncio.Future[Message]) -> None:
        self.addr = addr
        self.seq = seq
        self.future = future


class BusMaster:
    """The master end of the bus (see the module docstring). Use ``async with`` or
    :meth:`start` / :meth:`close`; :meth:`request` and :meth:`broadcast` start the reader on
    first use if needed. The stream is closed by its owner, not here."""

    #: on a stream that offers ``set_receiver`` (a simulated bus drop), read by callbacks: each
    #: delivery is dispatched as it arrives instead of waking the reader task
    callback_reads = True

    def __init__(
        self,
        stream: ByteStream,
        *,
        baud: float,
        turnaround: float | None = None,
        margin: float = DEFAULT_MARGIN,
        retries: int = DEFAULT_RETRIES,
        give_up: float = DEFAULT_GIVE_UP,
        seq_start: int | None = None,
        bits_per_byte: int = BITS_PER_BYTE,
    ) -> None:
        self.policy = policy = BusPolicy(LineTiming(baud, turnaround, bits_per_byte),
                                         margin=margin, retries=retries, give_up=give_up)
        self.stream = stream
        #: the line's timing: wire times, the turnaround, the reply window
        self.timing = timing = policy.timing
        self.baud = timing.baud
        self.byte_time = timing.byte_time
        self.turnaround = timing.turnaround
        self.margin = margin
        self.retries = retries
        #: seconds a slave must have been silent before it is given up (0: after one request's
        #: ``1 + retries`` attempts)
        self.give_up = give_up
        self.stats = MasterStats()
        self.decoder = Decoder()
        self._seq_start = seq_start
        self._seqs: dict[int, int] = {}
        self._bcast_seq = 0 if seq_start is None else seq_start
        self._unreachable: set[int] = set()
        #: per slave: loop time of the first copy of a request still unanswered (its silence)
        self._silent_since: dict[int, float] = {}
        self._lock = asyncio.Lock()  # the line: one attempt at a time
        self._slave_locks: dict[int, asyncio.Lock] = {}  # one transaction per slave at a time
        #: emergency stops so far: a transaction begun before the last one sends no more copies
        self._stops = 0
        self._inflight: _InFlight | None = None
        #: a transaction whose reply may still come: (its future, its deadline, whether its
        #: deadline has passed, so that the retry's quiet gap applies); see :meth:`_settle`
        self._abandoned: tuple[asyncio.Future[Message], float, bool] | None = None
        self._reader: asyncio.Task[None] | None = None
        self._link_error: BaseException | None = None
        #: loop time of the last bytes heard (for the quiet gap before a retry)
        self.last_rx = -math.inf
        self._listeners: list[TransactionListener] = []
        self._windows: dict[int, float] = {}

    # -- reports -----------------------------------------------------------------------------

    def add_listener(self, listener: TransactionListener) -> Callable[[], None]:
        """Call ``listener`` with a :class:`~hexotica.node.telemetry.Transaction` at the end
        of every request, answered or not, and of every broadcast (an emergency stop's copies
        included, one each); returns the function that removes it.

        The master's own account: ``t`` is the loop time the request was made, ``attempts``
        the copies actually written, ``rtt`` the round trip from the first write to the reply
        (nan without one), and ``wait`` the time from the request to its first write (the
        slave's previous transaction, the line, a late reply's quiet gap: not part of the
        round trip). A listener runs inside the master: it must be quick and must not raise.
        """
        self._listeners.append(listener)

        def remove() -> None:
            with contextlib.suppress(ValueError):
                self._listeners.remove(listener)

        return remove

    def _report(self, transaction: Transaction) -> None:
        for listener in self._listeners:
            listener(transaction)

    # -- timing ------------------------------------------------------------------------------

    def wire_time(self, nbytes: int) -> float:
        """Seconds ``nbytes`` occupy the line at the baud rate."""
        return self.timing.wire_time(nbytes)

    def reply_window(self, request_bytes: int) -> float:
        """Seconds from writing a request of ``request_bytes`` to its reply deadline (the
        timing's, kept per length: a request has one of a handful)."""
        window = self._windows.get(request_bytes)
        if window is None:
            window = self._windows[request_bytes] = self.timing.reply_window(request_bytes,
                                                                             self.margin)
        return window

    @property
    def quiet_gap(self) -> float:
        """The shortest wait between a missed deadline and the retry."""
        return self.timing.quiet_gap

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> asyncio.Task[None]:
        """Start the reader task on the running loop (idempotent)."""
        if self._reader is None or self._reader.done():
            self._link_error = None
            self._reader = asyncio.get_running_loop().create_task(self.run(), name="bus master")
        return self._reader

    async def run(self) -> None:
        """The reader: decode everything that arrives and hand replies to the request in
        flight. Returns when the stream closes or fails (a waiting request, and the next
        one, then raise that error)."""
        loop = asyncio.get_running_loop()
        try:
            if self.callback_reads and isinstance(self.stream, CallbackStream):
                await self._read_by_callbacks(loop, self.stream.set_receiver)
            while True:
                data = await self.stream.read()
                self.last_rx = loop.time()
                for frame in self.decoder.feed(data):
                    self._dispatch(frame)
        except Exception as exc:  # closed, or a failing port: the next request raises it
            self._link_error = exc
        finally:
            flight = self._inflight
            if flight is not None and not flight.future.done():
                if self._abandoned is not None and self._abandoned[0] is flight.future:
                    flight.future.cancel()  # nobody waits for it any more
                else:
                    flight.future.set_exception(self._link_error or LinkClosed("reader stopped"))

    async def _read_by_callbacks(
        self, loop: asyncio.AbstractEventLoop,
        set_receiver: Callable[[Callable[[bytes], None] | None, Callable[[], None] | None],
                               None],
    ) -> None:
        """The reader on a simulated bus drop: each delivery decoded and dispatched as it
        arrives (no task wake-up per delivery); raises as :meth:`run`'s loop would."""
        served: asyncio.Future[None] = loop.create_future()

        def on_data(data: bytes) -> None:
            if served.done():
                return
            self.last_rx = loop.time()
            try:
                for frame in self.decoder.feed(data):
                    self._dispatch(frame)
            except Exception as exc:
                served.set_exception(exc)

        def on_close() -> None:
            if not served.done():
                served.set_exception(LinkClosed("link closed"))

        set_receiver(on_data, on_close)
        try:
            await served
        finally:
            set_receiver(None, None)

    async def close(self) -> None:
        """Stop the reader task."""
        if self._reader is not None:
            self._reader.cancel()
            with contextlib.suppress(asyncio.CancelledError, LinkClosed):
                await self._reader
            self._reader = None

    async def __aenter__(self) -> BusMaster:
        self.start()
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.close()

    def _dispatch(self, frame: Frame) -> None:
        st = self.stats
        if not frame.reply:
            st.not_replies += 1
            return
        flight = self._inflight
        if flight is None or frame.addr != flight.addr or frame.seq != flight.seq:
            st.stray_replies += 1
            return
        if isinstance(frame.message, Invalid):
            st.invalid_replies += 1
            return
        if not flight.future.done():
            flight.future.set_result(frame.message)

    # -- reachability ------------------------------------------------------------------------

    def reachable(self, addr: int) -> bool:
        """False while ``addr`` is marked unreachable (its last transaction got no reply)."""
        return addr not in self._unreachable

    @property
    def unreachable(self) -> frozenset[int]:
        return frozenset(self._unreachable)

    async def probe(self, addr: int, leg: int = 0) -> bool:
        """Ask ``addr`` for ``leg``'s status, retries as for any request; True if it answered
        (any answer, NAK included, clears the unreachable mark)."""
        try:
            await self.request(addr, ReqStatus(leg))
        except SlaveUnreachable:
            return False
        return True

    # -- transactions ------------------------------------------------------------------------

    def _next_seq(self, addr: int) -> int:
        seq = self._seqs.get(addr)
        if seq is None:
            seq = random.randrange(256) if self._seq_start is None else self._seq_start
        else:
            seq = (seq + 1) % 256
        self._seqs[addr] = seq
        return seq

    async def request(self, addr: int, message: Message) -> Message:
        """Send ``message`` to slave ``addr`` and return its reply: Ack, Nak or SndStatus.

        A Nak is returned (it is an answer). Raises :class:`SlaveUnreachable` when the slave
        stayed silent for ``give_up`` seconds (and ``retries`` retries),
        :class:`~hexotica.proto.RemoteProtocolError` when the reply does not answer the request
        (an Ack for another instruction, a status for another leg),
        :class:`EmergencyStopped` if :meth:`emergency_stop` is called meanwhile, and
        :class:`~hexotica.devices.LinkClosed` if the stream closes meanwhile.
        """
        if not 1 <= addr <= 255:
            raise ValueError(f"a slave address is 1..255, got {addr}")
        self.start()
        lock = self._slave_locks.get(addr)
        if lock is None:  # (not setdefault: that would make a Lock per request)
            lock = self._slave_locks[addr] = asyncio.Lock()
        record = _Attempts(asyncio.get_running_loop().time())
        reply: Message | None = None
        try:
            async with lock:
                reply = await self._transact(addr, message, record)
            return reply
        finally:
            if self._listeners:
                self._report(Transaction(record.asked, addr, message, reply, record.copies,
                                         record.rtt, record.first - record.asked))

    def silence(self, addr: int) -> float:
        """Seconds ``addr`` has been silent: since the first copy of a request to it that is
        still unanswered; 0 when its last request was answered."""
        since = self._silent_since.get(addr)
        return 0.0 if since is None else asyncio.get_running_loop().time() - since

    async def _transact(self, addr: int, message: Message, record: _Attempts) -> Message:
        loop = asyncio.get_running_loop()
        st, per = self.stats, self.stats.slave(addr)
        st.requests += 1
        per.requests += 1
        seq = self._next_seq(addr)
        wire = encode(Frame(addr=addr, seq=seq, message=message))
        window = self.reply_window(len(wire))
        least = 1 if addr in self._unreachable else 1 + self.retries  # attempts at least
        stops = self._stops
        future: asyncio.Future[Message] = loop.create_future()
        attempt = 0
        try:
            while True:
                async with self._lock:
                    await self._settle()
                    if self._stops != stops:
                        raise EmergencyStopped(f"emergency stop: {message!r} to slave {addr} "
                                               "not sent again")
                    if self._link_error is not None:
                        raise self._link_error
                    sent = loop.time()
                    if attempt == 0:
                        record.first = sent
                        st.sent[addr, seq, message] += 1
                    else:
                        st.retries += 1
                        per.retries += 1
                    self._silent_since.setdefault(addr, sent)
                    deadline = sent + window
                    self._inflight = _InFlight(addr, seq, future)
                    keep = False  # leave _inflight to _settle: a reply is still expected
                    try:
                        await self.stream.write(wire)
                        record.copies += 1
                        try:
                            async with asyncio.timeout_at(deadline):
                                reply = await asyncio.shield(future)
                        except TimeoutError:
                            st.timeouts += 1
                            per.timeouts += 1
                            silent = loop.time() - self._silent_since[addr]
                            if attempt + 1 >= least and silent >= self.give_up:
                                # Given up: a reply to the last copy may have started by its
                                # deadline and still be on the line. We raise at once, but the
                                # next request or broadcast, maybe to another slave, first waits
                                # the quiet gap a retry would have (:meth:`_settle`).
                                keep = True
                                self._abandoned = (future, deadline, True)
                                st.unreachable += 1
                                per.unreachable += 1
                                self._unreachable.add(addr)
                                raise SlaveUnreachable(addr, attempt + 1, message,
                                                       silent) from None
                        else:
                            if attempt and loop.time() < (
                                sent + self.wire_time(len(wire)) + self.turnaround
                            ):
                                # Too soon to answer the copy just sent: this answers an
                                # earlier one, and the slave's (cached) answer to the last copy
                                # is still to come. The next frame waits for it
                                # (:meth:`_settle`) rather than collide with it.
                                keep = True
                                self._expect_duplicate(addr, seq, deadline)
                            return self._accept(addr, seq, message, reply, record)
                        # missed: the quiet gap is waited out here, not inside the handler
                        # above (compiled by mypyc, a coroutine suspended in an except block
                        # leaves that exception as the thread's current one for other tasks)
                        if await self._quiet_gap(deadline, future):
                            return self._accept(addr, seq, message, future.result(), record)
                    except asyncio.CancelledError:
                        # Abandoned with a reply possibly on its way: the next request or
                        # broadcast must not drive the line into it, so it waits for it first
                        # (:meth:`_settle`).
                        if not future.done():
                            keep = True
                            self._abandoned = (future, deadline, False)
                        raise
                    finally:
                        if not keep:
                            self._inflight = None
                # missed, and not given up: the line is free for other slaves' requests
                # before the next copy
                attempt += 1
        finally:
            if not future.done() and (self._abandoned is None or self._abandoned[0] is not future):
                future.cancel()

    def _expect_duplicate(self, addr: int, seq: int, deadline: float) -> None:
        future: asyncio.Future[Message] = asyncio.get_running_loop().create_future()
        self._inflight = _InFlight(addr, seq, future)
        self._abandoned = (future, deadline, False)
        self.stats.duplicates_expected += 1

    async def _settle(self) -> None:
        """After a cancelled transaction, or one given up: wait for its reply (until its
        deadline, or for one given up the quiet gap after it, as before a retry), then a
        turnaround of quiet, so that what we send next does not collide with that reply."""
        abandoned, self._abandoned = self._abandoned, None
        if abandoned is None:
            return
        future, deadline, missed = abandoned
        try:
            with contextlib.suppress(TimeoutError, Exception):
                if missed:
                    await self._quiet_gap(deadline, future)
                else:
                    async with asyncio.timeout_at(deadline):
                        await asyncio.shield(future)
        finally:
            self._inflight = None
            if not future.done():
                future.cancel()
        loop = asyncio.get_running_loop()
        delay = self.last_rx + self.turnaround - loop.time()
        if delay > 0:
            await asyncio.sleep(delay)

    async def _quiet_gap(self, deadline: float, future: asyncio.Future[Message]) -> bool:
        """Wait out the gap before a retry; True if the reply came meanwhile (it is late, but it
        is the answer: a retry would only fetch the same one from the slave's cache)."""
        loop = asyncio.get_running_loop()
        earliest = deadline + self.quiet_gap
        latest = deadline + 2 * (self.quiet_gap + self.turnaround)
        # listen before talking: a reply on the line when the retry is due (it began during
        # the gap, or while a loop that woke late was not looking) is waited for to its end;
        # for one reply's time and a turnaround at most from the first look
        sense: Callable[[], float] | None = getattr(self.stream, "line_busy_until", None)
        hold = math.nan
        listened = waited = False
        while True:
            at = min(latest, max(earliest, self.last_rx + self.turnaround))
            if at <= (now := loop.time()):
                if future.done() or sense is None:
                    return future.done()
                if math.isnan(hold):
                    hold = now + self.quiet_gap + self.turnaround
                # the first burst heard is waited for to its end, however late the loop runs;
                # more only until ``hold`` (a line that keeps babbling is noise)
                busy = sense() if not waited or now < hold else -math.inf
                if busy <= now:
                    if listened:
                        return False
                    # What is already due on this loop goes first: a slave that shares a
                    # starved loop with us (the simulation) sends its late reply in the turns
                    # after our wake-up, and would otherwise start it just after our retry.
                    for _ in range(LISTEN_TURNS):
                        await asyncio.sleep(0)
                    listened = True
                    continue
                listened, waited = False, True
                at = busy + self.turnaround
            try:
                async with asyncio.timeout_at(at):
                    await asyncio.shield(future)
            except TimeoutError:
                continue
            return True

    def _accept(
        self, addr: int, seq: int, request: Message, reply: Message, record: _Attempts
    ) -> Message:
        st, per = self.stats, self.stats.slave(addr)
        if not answers(request, reply):
            raise RemoteProtocolError(
                f"slave {addr} answered {request!r} with {reply!r}, which does not answer it"
            )
        st.replies += 1
        per.replies += 1
        if acknowledges(request, reply):
            st.acknowledged[addr, seq, request] += 1
        else:  # answers() holds: a NAK
            st.naks += 1
            per.naks += 1
        # the round trip: from the transaction's first write to its reply, retries included
        record.rtt = rtt = asyncio.get_running_loop().time() - record.first
        st.record_rtt(rtt)
        since = self._silent_since.pop(addr, None)
        if since is not None:
            per.longest_silence = max(per.longest_silence,
                                      asyncio.get_running_loop().time() - since)
        self._unreachable.discard(addr)
        return reply

    async def broadcast(self, message: Message) -> None:
        """Send ``message`` to every slave (STOP_LEG or DIRN for ALL_LEGS, or QUIT); no reply.

        Returns once its wire time plus a turnaround has passed, so the next request cannot
        collide with it. Raises :class:`~hexotica.proto.LocalProtocolError` for a message that
        may not be broadcast.
        """
        self.start()
        loop = asyncio.get_running_loop()
        asked = loop.time()
        async with self._lock:
            await self._settle()
            seq = self._bcast_seq
            self._bcast_seq = (seq + 1) % 256
            wire = encode(Frame(addr=0, seq=seq, message=message, broadcast=True))
            if self._link_error is not None:
                raise self._link_error
            sent = loop.time()
            await self.stream.write(wire)
            self.stats.broadcasts += 1
            if self._listeners:  # a broadcast has no reply: one copy, no round trip
                self._report(Transaction(asked, 0, message, None, 1, math.nan, sent - asked))
            delay = sent + self.wire_time(len(wire)) + self.turnaround - loop.time()
            if delay > 0:
                await asyncio.sleep(delay)

    # -- emergency stop ----------------------------------------------------------------------

    @property
    def emergency_period(self) -> float:
        """Seconds between two copies of :meth:`emergency_stop`'s STOP_LEG: its wire time, a
        reply's and a turnaround, so that one reply already on the line (the answer to the
        request in flight) can garble one copy at most."""
        stop = len(encode(Frame(addr=0, seq=0, message=StopLeg(ALL_LEGS), broadcast=True)))
        return self.wire_time(stop) + self.quiet_gap + self.turnaround

    def emergency_stop_bound(self, copies: int = EMERGENCY_COPIES) -> float:
        """The longest :meth:`emergency_stop` takes, seconds; the margin plays no part."""
        return copies * self.emergency_period + EMERGENCY_WRITE_ALLOWANCE

    async def emergency_stop(self, copies: int = EMERGENCY_COPIES) -> int:
        """Broadcast STOP_LEG for every leg ``copies`` times, now; the copies written.

        Nothing acknowledges a broadcast and the line may be noisy, so it is sent more than once,
        one :attr:`emergency_period` apart. It does not wait for the line: the request in
        flight, and every request begun before this call, raises :class:`EmergencyStopped` and
        sends no further copy (a retried MOVE_LEG after the STOP would start the leg again).
        Requests made after it go on as usual. Returns within :meth:`emergency_stop_bound`
        whatever the margin and the stream (a write that blocks is given up, and so is a closed
        link: the copies written so far are returned).
        """
        if copies < 1:
            raise ValueError(f"copies must be at least 1, got {copies}")
        loop = asyncio.get_running_loop()
        self._stops += 1
        flight = self._inflight
        abandoned = None if self._abandoned is None else self._abandoned[0]
        if flight is not None and not flight.future.done() and flight.future is not abandoned:
            # the request's own task waits for it: it raises at once (an abandoned one is left
            # to :meth:`_settle`, which the next request runs to keep off its reply)
            flight.future.set_exception(EmergencyStopped("emergency stop during the request"))
        period = self.emergency_period
        written = 0
        with contextlib.suppress(TimeoutError, LinkClosed, OSError):
            async with asyncio.timeout(self.emergency_stop_bound(copies)):
                for _ in range(copies):
                    seq = self._bcast_seq
                    self._bcast_seq = (seq + 1) % 256
                    frame = Frame(addr=0, seq=seq, message=StopLeg(ALL_LEGS), broadcast=True)
                    sent = loop.time()
                    at = sent + period
                    await self.stream.write(encode(frame))
                    written += 1
                    self.stats.broadcasts += 1
                    self.stats.emergency_copies += 1
                    if self._listeners:
                        self._report(Transaction(sent, 0, frame.message, None, 1, math.nan, 0.0))
                    await asyncio.sleep(max(0.0, at - loop.time()))
        return written
