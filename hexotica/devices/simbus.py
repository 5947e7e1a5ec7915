"""A simulated half-duplex multi-drop line (two-wire RS-485), on whatever clock the loop runs.

Theory of operation
-------------------
Every drop (:meth:`SimBus.attach`) has a UART: a write queues its bytes behind what that drop
is still sending, and each byte then occupies the line for ``bits_per_byte / baudrate`` seconds
(10 bits for 8N1; the line's :class:`~hexotica.proto.wire.LineTiming`, as the bus master's).
A write is one *burst* ``[start, end)``. Nothing listens before talking
(RS-485 has no carrier sense), so when bursts of two drops overlap in time, the bytes that
overlap are garbled in both: a collision, as on a real line. Bytes reach every other drop (and
the sender too when ``echo`` is on: a two-wire transceiver hears itself) when the burst's last
stop bit ends, plus any injected latency. Because a burst that could collide with another must
start before that one ends, every collision is known by then, so delivery at the end is exact.

Time is the running loop's: ``loop.time()`` and ``loop.call_at``. The bus owns no task except
the noise generator (only when garbage bursts are configured), so it runs the same on the real
loop and on a virtual-time loop, where its timing is exact to the byte.

On a real clock a timer fires late when the process was not running at the time (a loaded
machine wakes it milliseconds late). A drop whose code knows when it means to talk writes with
:meth:`Drop.write_at`: the burst starts at that absolute line time, or at the line time the
drop's code has reached (:meth:`Drop.line_now`: its last received stop bit plus the real time
its code has run since the bus handed it those bytes), whichever is later. So the bus's own late
delivery does not push the line's timeline, and a late wake-up is not carried forward from one
transaction to the next: the loop catches up. A node's own work still counts in full, bytes
still take their wire time, no byte reaches a drop before its last stop bit's line time, and a
timed burst never starts before the end of a burst already delivered (so delivery stays exact).

Faults (:class:`BusFaults`) draw from the bus's own seeded ``random.Random``, so a run replays
exactly: line noise (bit error rate, dropped bytes) is applied to each burst as it is delivered
and is heard the same by every drop; garbage bursts arrive as a Poisson process and occupy the
line like any sender (so they collide too; a burst that finds :data:`GARBAGE_BACKLOG` byte
times of garbage already queued is absorbed, so noise beyond the line's capacity saturates it
rather than queueing for ever); latency is added to deliveries, never reordering
them; a drop can go silent (it neither drives nor hears the line) at random, as a Poisson
process with exponential episodes, or by :meth:`SimBus.silence`.

A drop is read either as a :class:`~hexotica.devices.streams.ByteStream` (``await read()``)
or, cheaper, by a receiver: :meth:`Drop.set_receiver` has each delivery handed to a callback
at the instant it arrives (no task wake-up, no ``Event``), and :meth:`Drop.send` puts bytes on
the line from plain code. The simulated slave serves its drop that way (node/slave.py).
"""

from __future__ import annotations

import asyncio
import math
import random
from collections import deque
from collections.abc import Callable

from hexotica.devices.bus_faults import BusFaults, BusStats, geometric_skip
from hexotica.devices.streams import Inbox, LinkClosed
from hexotica.proto.wire import BITS_PER_BYTE, LineTiming

#: byte times of garbage the line may have queued ahead of now; a burst beyond that is absorbed
#: (the line is all noise already). Without the bound, garbage faster than the line carries
#: queued without end, and every new burst scanned the queue: quadratic, a walk that never ended.
GARBAGE_BACKLOG = 64

#: stands in for the delivery timer while a spin is in progress
_SPINNING = object()


class _Burst:
    __slots__ = ("data", "end", "source", "start")

    def __init__(self, source: Drop | None, start: float, end: float, data: bytes) -> None:
        self.source = source
        self.start = start
        self.end = end
        self.data = bytearray(data)


class Drop:
    """One station on a :class:`SimBus`: a :class:`~hexotica.devices.streams.ByteStream`."""

    def __init__(self, bus: SimBus, name: str) -> None:
        self.bus = bus
        self.name = name
        self._inbox = Inbox()
        #: when this drop's UART finishes sending what it was given
        self.tx_end = 0.0
        self.forced_silent = False
        self.silent_until = -math.inf
        self.next_silence: float | None = None  # drawn at the first look, on the line's clock
        self.bytes_received = 0
        #: line time at which the last burst this drop heard ended (its last stop bit): what a
        #: UART's receive interrupt would timestamp, whenever the reader gets to run
        self.rx_time = -math.inf
        #: how late the bus handed this drop those bytes: the delivery timer's lateness on a
        #: real clock (0 on virtual time; injected latency is not lateness)
        self.rx_lateness = 0.0
        self._on_data: Callable[[bytes], None] | None = None
        self._on_close: Callable[[], None] | None = None

    def line_now(self) -> float:
        """The line time this drop's code has reached: the loop's time less ``rx_lateness``.

        That is when the bytes were due to it (``rx_time`` plus any injected latency) plus the
        real time since the bus handed them over: what its code did after it got them counts,
        the bus's late delivery does not.
        """
        return self.bus.time() - self.rx_lateness

    async def read(self) -> bytes:
        return await self._inbox.get()

    async def write(self, data: bytes) -> None:
        self.bus._transmit(self, bytes(data))
        await asyncio.sleep(0)

    async def write_at(self, data: bytes, at: float) -> None:
        """Send ``data`` starting at line time ``at``, as a UART started by a hardware timer.

        The burst starts at the latest of ``at``, :meth:`line_now` (the code was late in its own
        right), the end of what this drop is still sending, and the end of the last burst the bus
        delivered. ``at`` in the future: the bus holds the bytes until then.
        """
        self.bus._transmit(self, bytes(data), at)
        await asyncio.sleep(0)

    def send(self, data: bytes) -> None:
        """Put ``data`` on the line now, from plain code (``write`` without the yield)."""
        self.bus._transmit(self, bytes(data))

    def line_busy_until(self) -> float:
        """Carrier sense: when the burst another drop (or noise) has on the line now ends, in
        line time; -inf when the line is quiet. A UART sees a start bit as it comes, before the
        burst's bytes are delivered (at its end): a master listens with this before a retry."""
        now = self.bus.time()
        return max((b.end for b in self.bus._active
                    if b.source is not self and b.start <= now < b.end), default=-math.inf)

    def set_receiver(self, on_data: Callable[[bytes], None] | None,
                     on_close: Callable[[], None] | None = None) -> None:
        """Hand every delivery to ``on_data(bytes)`` as it arrives (``rx_time`` already set),
        instead of the inbox that :meth:`read` drains; ``on_close()`` is called once if the
        drop is closed meanwhile. None restores :meth:`read`. A receiver must not put bytes on
        the line from inside ``on_data`` (schedule them: the bus is delivering)."""
        if on_data is not None and self._inbox.pending():
            on_data(self._inbox.take())
        self._on_data = on_data
        self._on_close = on_close if on_data is not None else None

    async def drain(self) -> None:
        """Wait until the last byte this drop wrote has left its UART."""
        delay = self.tx_end - self.bus.time()
        if delay > 0:
            await asyncio.sleep(delay)

    async def close(self) -> None:
        self.bus._detach(self)
        self._closed()

    def _closed(self) -> None:
        self._inbox.close()
        on_close, self._on_data, self._on_close = self._on_close, None, None
        if on_close is not None:
            on_close()

    def silent(self, now: float) -> bool:
        return self.forced_silent or now < self.silent_until

    def __repr__(self) -> str:
        return f"Drop({self.name!r})"


class SimBus:
    """One half-duplex line shared by drops (see the module docstring)."""

    def __init__(self, baudrate: float, *, echo: bool = False, faults: BusFaults | None = None,
                 rng: random.Random | None = None, bits_per_byte: int = BITS_PER_BYTE,
                 spin: float = 0.0) -> None:
        if not 0 < baudrate < math.inf:
            raise ValueError(f"baud rate must be positive and finite, got {baudrate}")
        #: the line's timing (wire time of a byte or a frame), as the bus master counts it
        self.timing = LineTiming(baudrate, bits_per_byte=bits_per_byte)
        if not 0 <= spin < math.inf:
            raise ValueError(f"spin must be finite and >= 0, got {spin}")
        self.baudrate = baudrate
        self.echo = echo
        #: on a real clock, wake this long before each delivery and yield to the loop until it
        #: is due (a busy wait, for precise timing on a loop that wakes late); 0: plain timers
        self.spin = spin
        self.faults = faults or BusFaults()
        self.rng = rng or random.Random(0)
        #: seconds one byte occupies the line (``timing.byte_time``, kept at hand for the hot path)
        self.byte_time = self.timing.byte_time
        self._stats = BusStats()
        self._drops: dict[str, Drop] = {}
        self._active: list[_Burst] = []
        self._loop: asyncio.AbstractEventLoop | None = None
        self._t0 = 0.0
        self._busy_until = -math.inf
        self._last_delivery = -math.inf
        #: line time at which the last delivered burst ended: no timed write starts before it
        self._delivered_until = -math.inf
        self._garbage_end = -math.inf
        self._ber_skip = geometric_skip(self.rng, self.faults.ber)
        self._drop_skip = geometric_skip(self.rng, self.faults.drop)
        self._noise: asyncio.TimerHandle | None = None
        self._pending: deque[tuple[float, _Burst]] = deque()
        self._timer: asyncio.TimerHandle | object | None = None
        self.closed = False

    # -- clock ---------------------------------------------------------------------------

    def _bind(self) -> asyncio.AbstractEventLoop:
        if self._loop is None:
            self._loop = asyncio.get_running_loop()
            self._t0 = self._loop.time()
            if self.faults.garbage > 0:
                self._schedule_noise()
        return self._loop

    def time(self) -> float:
        """The line's clock: the running loop's ``time()``."""
        return self._bind().time()

    # -- drops ---------------------------------------------------------------------------

    def attach(self, name: str) -> Drop:
        """A new drop on the line, named for statistics and :meth:`silence`."""
        if self.closed:
            raise LinkClosed("bus closed")
        if name in self._drops:
            raise ValueError(f"a drop named {name!r} is already attached")
        drop = Drop(self, name)
        self._drops[name] = drop
        self._stats.sent_by.setdefault(name, 0)
        return drop

    @property
    def drops(self) -> list[str]:
        return list(self._drops)

    def silence(self, name: str, silent: bool = True) -> None:
        """Make a drop go silent (neither drives nor hears the line) or come back."""
        self._drops[name].forced_silent = silent

    def _detach(self, drop: Drop) -> None:
        if self._drops.get(drop.name) is drop:
            del self._drops[drop.name]
        self._unplug(drop)

    def _unplug(self, drop: Drop) -> None:
        """A drop that leaves stops driving the line after the byte it is sending.

        Its bursts not yet begun are withdrawn and the one on the line ends with the current
        byte (its delivery keeps its time). Otherwise what a departed drop had queued on its
        UART would still occupy the line, and collide with the others, for as long as it lasted.
        """
        if self._loop is None or drop.tx_end <= (now := self._loop.time()):
            return
        drop.tx_end = now
        bt = self.byte_time
        for burst in self._active:
            if burst.source is drop and burst.start < now < burst.end:
                sent = math.ceil((now - burst.start) / bt - 1e-6)
                del burst.data[sent:]
                burst.end = burst.start + sent * bt

        def withdrawn(burst: _Burst) -> bool:
            return burst.source is drop and burst.start >= now

        kept = deque(item for item in self._pending if not withdrawn(item[1]))
        if len(kept) == len(self._pending):
            return
        self._pending = kept
        self._active = [b for b in self._active if not withdrawn(b)]
        if isinstance(self._timer, asyncio.TimerHandle):  # the head may have gone: re-arm
            self._timer.cancel()
            self._timer = None
            if kept:
                self._arm()

    def _update_silence(self, drop: Drop, now: float) -> None:
        f = self.faults
        if f.silence <= 0:
            return
        if drop.next_silence is None:
            drop.next_silence = now + self.rng.expovariate(f.silence)
        while now >= drop.next_silence:
            drop.silent_until = drop.next_silence + self.rng.expovariate(1.0 / f.silence_time)
            drop.next_silence = drop.silent_until + self.rng.expovariate(f.silence)
            self._stats.silences += 1

    def close(self) -> None:
        """Detach every drop (their reads end with LinkClosed) and stop the noise."""
        self.closed = True
        for timer in (self._noise, self._timer):
            if isinstance(timer, asyncio.TimerHandle):
                timer.cancel()
        self._pending.clear()
        drops = list(self._drops.values())
        self._drops.clear()
        for drop in drops:
            drop._closed()

    # -- the line ------------------------------------------------------------------------

    def _transmit(self, drop: Drop, data: bytes, at: float | None = None) -> None:
        if self.closed or self._drops.get(drop.name) is not drop:
            raise LinkClosed(f"{drop.name}: not on the bus")
        if not data:
            return
        now = self.time()
        if at is None:
            start = max(now, drop.tx_end)
        else:
            start = max(at, drop.line_now(), drop.tx_end, self._delivered_until)
        end = start + len(data) * self.byte_time
        drop.tx_end = end
        st = self._stats
        st.bytes_sent += len(data)
        st.delimiters += data.count(0)
        st.sent_by[drop.name] = st.sent_by.get(drop.name, 0) + len(data)
        self._update_silence(drop, start)
        if drop.silent(start):
            st.silenced_bytes += len(data)
            return
        self._put_on_line(_Burst(drop, start, end, data), now)

    def _put_on_line(self, burst: _Burst, now: float) -> None:
        # keep every burst a timed write could still overlap (none before the last delivery)
        self._active = [b for b in self._active if b.end > min(now, self._delivered_until)]
        for other in self._active:
            if other.source is not burst.source and other.start < burst.end \
                    and burst.start < other.end:
                self._collide(other, burst)
        self._active.append(burst)
        st = self._stats
        st.busy_time += max(0.0, burst.end - max(burst.start, self._busy_until))
        self._busy_until = max(self._busy_until, burst.end)
        f = self.faults
        at = burst.end + f.latency + (self.rng.random() * f.jitter if f.jitter else 0.0)
        at = max(at, self._last_delivery)  # latency never reorders bytes on the line
        self._last_delivery = at
        # A FIFO with one timer for its head: the loop's timer heap is not stable for equal
        # times, and equal delivery times are common once latency clamps them.
        self._pending.append((at, burst))
        if self._timer is None:
            self._arm()

    def _arm(self) -> None:
        assert self._loop is not None
        at = self._pending[0][0]
        if self.spin > 0 and not getattr(self._loop, "is_virtual", False):
            at -= self.spin
        self._timer = self._loop.call_at(at, self._flush)

    def _flush(self) -> None:
        self._timer = None
        pending = self._pending
        if self.closed or not pending:  # empty: a departed drop's bursts were withdrawn
            return
        due = pending[0][0]
        assert self._loop is not None
        if self.spin > 0 and self._loop.time() < due and \
                not getattr(self._loop, "is_virtual", False):
            self._loop.call_soon(self._flush)  # spin: one loop iteration, then look again
            self._timer = _SPINNING
            return
        while pending and pending[0][0] <= due:
            self._deliver(*pending.popleft())
        if pending:
            self._arm()

    def _overlap(self, burst: _Burst, start: float, end: float) -> range:
        bt = self.byte_time
        first = max(0, math.floor((start - burst.start) / bt + 1e-6))
        last = min(len(burst.data), math.ceil((end - burst.start) / bt - 1e-6))
        return range(first, last)

    def _collide(self, a: _Burst, b: _Burst) -> None:
        """Garble the bytes of ``a`` and ``b`` that were on the line at the same time."""
        start, end = max(a.start, b.start), min(a.end, b.end)
        hit = [(burst, self._overlap(burst, start, end)) for burst in (a, b)]
        if not hit[0][1] and not hit[1][1]:
            # Bursts that touch within float rounding (a timer that fired a femtosecond early)
            # share no byte: not a collision.
            return
        self._stats.collisions += 1
        for burst, overlap in hit:
            for i in overlap:
                burst.data[i] = self.rng.randrange(256)
                self._stats.collided_bytes += 1

    def _line_noise(self, data: bytearray) -> bytes:
        st, f = self._stats, self.faults
        bits = 8 * len(data)
        while self._ber_skip < bits:
            data[self._ber_skip >> 3] ^= 1 << (self._ber_skip & 7)
            st.bit_errors += 1
            self._ber_skip += 1 + geometric_skip(self.rng, f.ber)
        self._ber_skip -= bits
        if self._drop_skip >= len(data):
            self._drop_skip -= len(data)
            return bytes(data)
        kept = bytearray()
        i = 0
        while self._drop_skip < len(data) - i:
            j = i + self._drop_skip
            kept += data[i:j]
            st.dropped_bytes += 1
            i = j + 1
            self._drop_skip = geometric_skip(self.rng, f.drop)
        self._drop_skip -= len(data) - i
        kept += data[i:]
        return bytes(kept)

    def _deliver(self, due: float, burst: _Burst) -> None:
        if self.closed:
            return
        self._delivered_until = max(self._delivered_until, burst.end)
        data = self._line_noise(burst.data)
        if not data:
            return
        now = burst.end
        assert self._loop is not None
        handed = self._loop.time()
        for drop in self._drops.values():
            if drop is burst.source and not self.echo:
                continue
            self._update_silence(drop, now)
            if drop.silent(now):
                continue
            drop.rx_time = now
            drop.rx_lateness = max(0.0, handed - due)
            drop.bytes_received += len(data)
            self._stats.bytes_delivered += len(data)
            if drop._on_data is not None:
                drop._on_data(data)
            else:
                drop._inbox.put(data)

    # -- noise ---------------------------------------------------------------------------

    def _schedule_noise(self, after: float = -math.inf) -> None:
        assert self._loop is not None
        at = max(self._loop.time(), after) + self.rng.expovariate(self.faults.garbage)
        self._noise = self._loop.call_at(at, self._garbage_burst)

    def _garbage_burst(self) -> None:
        if self.closed:
            return
        now = self.time()
        backlog = GARBAGE_BACKLOG * self.byte_time
        if self._garbage_end > now + backlog:
            # Every arrival until the backlog falls below the bound would be absorbed too; the
            # process is memoryless, so it restarts then, without a timer per lost burst.
            self._stats.garbage_absorbed += 1
            self._schedule_noise(after=self._garbage_end - backlog)
            return
        n = self.rng.randint(1, self.faults.garbage_len)
        data = bytes(self.rng.randrange(256) for _ in range(n))
        start = max(now, self._garbage_end)
        self._garbage_end = start + n * self.byte_time
        self._stats.garbage_bursts += 1
        self._stats.garbage_bytes += n
        self._put_on_line(_Burst(None, start, self._garbage_end, data), now)
        self._schedule_noise()

    @property
    def stats(self) -> BusStats:
        """The statistics (live, not a copy), with ``elapsed`` brought up to now."""
        if self._loop is not None and not self._loop.is_closed():
            self._stats.elapsed = self._loop.time() - self._t0
        return self._stats
