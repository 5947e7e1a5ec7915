"""``hexotica fuzz``: throw random and mutated byte streams at the decoder, and say what happened.

Theory of operation
-------------------
A seeded generator builds valid frames of every kind and, case by case, either sends one
intact or damages it: bit flips, dropped, inserted and overwritten bytes, truncations,
splices of two frames, garbage bursts, runs too long for any frame, empty frames. The cases
are concatenated and fed to ONE long-lived :class:`~hexotica.proto.Decoder` in random cuts, so
that state carried between calls is exercised as much as the per-frame checks.

What is checked, beyond "it never raises":

* every intact frame comes out, in order (damage to a frame must never cost its neighbours);
* the decoder's buffer never exceeds :data:`~hexotica.proto.MAX_WIRE_RUN`;
* for a sample of the pieces, the fast decoder and the construct reference agree.

A damaged frame that still passes every check and comes out as *another* frame is counted
as an accepted corruption: that is the residual error rate of CRC-16 (about 2^-16 per
corruption that keeps the length consistent), reported, not a bug. Exceptions and the other
violations are bugs: the run ends with exit status 1 and the seed that replays it.
"""

from __future__ import annotations

import argparse
import binascii
import math
import random
import time
import traceback
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from cobs import cobs as _cobs

from hexotica.cli.options import integer, real
from hexotica.errors import HexoticaError
from hexotica.proto import (
    ALL_LEGS,
    MAX_WIRE_RUN,
    Ack,
    Decoder,
    Dirn,
    DropReason,
    ErrorRecord,
    Frame,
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
    decode_piece,
    encode,
    reference,
)
from hexotica.proto.replies import ACKED


class FuzzFailure(HexoticaError):
    """The decoder raised, lost an intact frame, overflowed or disagreed with construct."""


def random_frame(rng: random.Random) -> Frame:
    """A valid frame of any kind, fields drawn over their whole ranges."""
    r = rng.randrange
    addr, seq = r(1, 256), r(256)
    kind = r(10)
    if kind == 0:
        return Frame(addr, seq, MoveLeg(r(255), r(4), r(256)))
    if kind == 1:
        return Frame(addr, seq, StartLeg(r(256), r(256)))
    if kind == 2:
        return Frame(addr, seq, StopLeg(r(256)))
    if kind == 3:
        return Frame(addr, seq, ReqStatus(r(255)))
    if kind == 4:
        return Frame(addr, seq, Dirn(r(256), r(-31416, 31417) / 10_000))
    if kind == 5:
        return Frame(addr, seq, Quit())
    if kind == 6:
        error = ErrorRecord(r(256), r(256), r(3), Severity(r(4)), bool(r(2)))
        return Frame(addr, seq, SndStatus(r(255), r(4), bool(r(2)), bool(r(2)), error), reply=True)
    if kind == 7:
        return Frame(addr, seq, Ack(rng.choice(ACKED)), reply=True)
    if kind == 8:
        return Frame(addr, seq, Nak(r(256), NakReason(r(1, 5))), reply=True)
    broadcasts: list[Message] = [
        StopLeg(ALL_LEGS),
        Dirn(ALL_LEGS, r(-31416, 31417) / 10_000),
        Quit(),
    ]
    return Frame(0, seq, rng.choice(broadcasts), broadcast=True)


def _flip(w: bytearray, rng: random.Random) -> None:
    for _ in range(rng.randint(1, 3)):
        w[rng.randrange(len(w))] ^= 1 << rng.randrange(8)


def _drop(w: bytearray, rng: random.Random) -> None:
    del w[rng.randrange(len(w))]


def _insert(w: bytearray, rng: random.Random) -> None:
    w.insert(rng.randrange(len(w) + 1), rng.choice([0, rng.randrange(256)]))


def _overwrite(w: bytearray, rng: random.Random) -> None:
    w[rng.randrange(len(w))] = rng.randrange(256)


def _truncate(w: bytearray, rng: random.Random) -> None:
    del w[rng.randrange(1, len(w)) :]


#: name -> mutation of one frame's wire bytes, in place
MUTATIONS: dict[str, Callable[[bytearray, random.Random], None]] = {
    "flip": _flip,
    "drop": _drop,
    "insert": _insert,
    "overwrite": _overwrite,
    "truncate": _truncate,
}


@dataclass
class FuzzReport:
    """Everything a run counted; ``failed`` says whether it found a bug."""

    seed: int
    cases: Counter[str] = field(default_factory=Counter)
    frames_sent: int = 0
    bytes_fed: int = 0
    feed_seconds: float = 0.0
    delivered: int = 0
    invalid: int = 0
    dropped: Counter[DropReason] = field(default_factory=Counter)
    accepted_corruptions: int = 0
    lost_intact: int = 0
    over_bound: int = 0
    reference_checked: int = 0
    reference_disagreements: list[str] = field(default_factory=list)
    exceptions: list[str] = field(default_factory=list)

    @property
    def failed(self) -> bool:
        return bool(
            self.exceptions or self.lost_intact or self.over_bound or self.reference_disagreements
        )

    @property
    def frames_per_second(self) -> float:
        return self.frames_sent / self.feed_seconds if self.feed_seconds else 0.0


class Fuzzer:
    """One seeded fuzzing run; call :meth:`batch` until satisfied, then read :attr:`report`."""

    def __init__(self, seed: int, *, reference_every: int = 64) -> None:
        self.rng = random.Random(seed)
        self.report = FuzzReport(seed)
        self.decoder = Decoder()
        self._reference_every = reference_every
        # sent frames not yet matched: (frame, intact); the decoder's output must walk this
        self._pending: list[tuple[Frame, bool]] = []

    def _case(self, out: bytearray) -> None:
        rng, rep = self.rng, self.report
        roll = rng.random()
        if roll < 0.40:
            frame = random_frame(rng)
            out += encode(frame)
            self._pending.append((frame, True))
            rep.cases["intact"] += 1
            rep.frames_sent += 1
        elif roll < 0.80:
            frame = random_frame(rng)
            wire = bytearray(encode(frame))
            name = rng.choice(list(MUTATIONS))
            MUTATIONS[name](wire, rng)
            self._check_reference(wire)
            out += wire
            self._pending.append((frame, False))
            rep.cases[name] += 1
            rep.frames_sent += 1
        elif roll < 0.88:  # two frames spliced at random points, no delimiter between
            fa, fb = random_frame(rng), random_frame(rng)
            a, b = encode(fa), encode(fb)
            out += a[: rng.randrange(1, len(a))] + b[rng.randrange(1, len(b)) :]
            self._pending += [(fa, False), (fb, False)]  # b survives whole if no byte of a is kept
            rep.cases["splice"] += 1
        elif roll < 0.92:
            self._forged(out)
            rep.cases["forged header/payload"] += 1
        elif roll < 0.96:
            junk = rng.randbytes(rng.randint(1, 100))
            out += junk if rng.random() < 0.5 else junk.replace(b"\0", b"")
            rep.cases["garbage"] += 1
        elif roll < 0.98:
            out += bytes(rng.randrange(1, 256) for _ in range(rng.randint(MAX_WIRE_RUN + 1, 300)))
            rep.cases["overlong run"] += 1
        else:
            out += b"\0" * rng.randint(1, 5)
            rep.cases["empty frames"] += 1

    def _forged(self, out: bytearray) -> None:
        # Right length and CRC around arbitrary ctl, addr and payload: the only way to reach
        # the ctl, address and message checks, which random damage almost never gets past.
        rng = self.rng
        ctl = rng.choice([0x40, 0x60, 0x68, 0x50, rng.randrange(256)])
        addr = rng.choice([0, rng.randrange(256)])
        payload = bytes([rng.choice([rng.randrange(1, 8), rng.randrange(256)])])
        payload += bytes(
            rng.choice([0, 1, 3, 255, rng.randrange(256)]) for _ in range(rng.randrange(10))
        )
        raw = bytes([ctl, addr, rng.randrange(256), len(payload)]) + payload
        piece = _cobs.encode(raw + binascii.crc_hqx(raw, 0xFFFF).to_bytes(2, "big"))
        self._check_reference(bytearray(piece))
        result = decode_piece(piece)
        if isinstance(result, Frame):
            self._pending.append((result, False))
        out += b"\0" + piece + b"\0"

    def _check_reference(self, wire: bytearray) -> None:
        if self.rng.randrange(self._reference_every):
            return
        for piece in bytes(wire).split(b"\0"):
            if not piece:
                continue
            self.report.reference_checked += 1
            fast, slow = decode_piece(piece), reference.decode_piece(piece)
            if fast != slow and len(self.report.reference_disagreements) < 5:
                self.report.reference_disagreements.append(f"{piece.hex()}: {fast!r} != {slow!r}")

    def _account(self, frames: list[Frame]) -> None:
        rep = self.report
        for frame in frames:
            # An output frame is one of the damaged frames sent before the next intact one, or
            # that intact one: intact frames come out in order and nothing overtakes them. The
            # same frame can be sent twice close together (there are only 768 broadcasts), so
            # an output equal to the intact frame is taken to be it, not a damaged copy.
            match = None
            for i, (sent, intact) in enumerate(self._pending):
                if intact:
                    if sent == frame:
                        match = i
                    break
                if sent == frame and match is None:
                    match = i
            if match is None:
                rep.accepted_corruptions += 1
            else:
                del self._pending[: match + 1]

    def batch(self, cases: int = 200) -> None:
        """Generate ``cases`` cases and feed them, in random cuts, to the decoder."""
        stream = bytearray()
        for _ in range(cases):
            self._case(stream)
        stream += b"\0"  # so every case is judged by the end of the batch
        data = bytes(stream)
        rep, rng = self.report, self.rng
        i = 0
        while i < len(data):
            n = rng.choice([1, rng.randint(1, 16), rng.randint(1, 512)])
            chunk = data[i : i + n]
            i += n
            start = time.perf_counter()
            try:
                frames = self.decoder.feed(chunk)
            except Exception:  # the whole point: report it, replace the decoder, go on
                rep.exceptions.append(traceback.format_exc(limit=4))
                self.decoder = Decoder()
                frames = []
            rep.feed_seconds += time.perf_counter() - start
            rep.bytes_fed += len(chunk)
            if self.decoder.buffered > MAX_WIRE_RUN:
                rep.over_bound += 1
            self._account(frames)
        # the batch ended with a delimiter: every case has been judged
        rep.lost_intact += sum(1 for _, ok in self._pending if ok)
        self._pending.clear()
        stats = self.decoder.stats
        rep.delivered, rep.invalid = stats.frames, stats.invalid
        rep.dropped = Counter({k: v for k, v in stats.dropped.items() if v})


#: the time limit when neither --seconds nor --frames is given
DEFAULT_SECONDS = 10.0


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--seconds",
        type=real(0, lo_open=True),
        default=None,
        metavar="S",
        help=f"time limit, a finite number > 0 (default: {DEFAULT_SECONDS:g}, or none with"
        " --frames); for an open-ended run give a large one and stop with Ctrl-C",
    )
    parser.add_argument(
        "--seed",
        type=integer(),
        default=None,
        metavar="N",
        help="seed of the generator (default: a random one, printed)",
    )
    parser.add_argument(
        "--frames",
        type=integer(1),
        default=None,
        metavar="N",
        help="stop after sending about N frames; alone, whatever the time (no time limit)",
    )


def _table(report: FuzzReport) -> object:
    from rich.table import Table

    t = Table(title=f"hexotica fuzz, seed {report.seed}", show_header=False)
    t.add_column(style="bold")
    t.add_column(justify="right")
    t.add_row("frames sent", f"{report.frames_sent:,}")
    t.add_row("bytes fed", f"{report.bytes_fed:,}")
    t.add_row("decoder throughput", f"{report.frames_per_second:,.0f} frames/s")
    for kind, count in sorted(report.cases.items()):
        t.add_row(f"  case: {kind}", f"{count:,}")
    t.add_row("delivered: valid / Invalid", f"{report.delivered:,} / {report.invalid:,}")
    for reason in DropReason:
        t.add_row(f"  dropped: {reason.value}", f"{report.dropped[reason]:,}")
    t.add_row("accepted corruptions (CRC-16 residual)", f"{report.accepted_corruptions:,}")
    t.add_row(
        "reference comparisons",
        f"{report.reference_checked:,}, {len(report.reference_disagreements)} disagreements",
    )
    t.add_row("intact frames lost", f"{report.lost_intact:,}")
    t.add_row("buffer over bound", f"{report.over_bound:,}")
    t.add_row("exceptions", f"{len(report.exceptions):,}")
    return t


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    seconds: float | None = args.seconds
    if seconds is None and args.frames is None:
        seconds = DEFAULT_SECONDS
    seed = args.seed if args.seed is not None else random.SystemRandom().randrange(2**32)
    console = Console()
    fuzzer = Fuzzer(seed)
    report = fuzzer.report
    started = time.monotonic()
    deadline = math.inf if seconds is None else started + seconds
    interrupted = False
    ended = ""
    columns = (
        TextColumn("[bold]fuzzing[/] seed {task.fields[seed]}"),
        BarColumn(),
        TextColumn(
            "{task.fields[frames]:,} frames, {task.fields[rate]:,.0f}/s, "
            "{task.fields[exceptions]} exceptions"
        ),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console, transient=True) as progress:
        # The bar follows the limit that binds: time, or frames when there is no time limit.
        total = seconds if seconds is not None else float(args.frames)
        task = progress.add_task(
            "fuzz", total=total, seed=seed, frames=0, rate=0.0, exceptions=0
        )
        try:
            while True:
                if args.frames is not None and report.frames_sent >= args.frames:
                    ended = f"--frames {args.frames:,} reached ({report.frames_sent:,} sent)"
                    break
                if time.monotonic() >= deadline:
                    assert seconds is not None
                    ended = f"--seconds {seconds:g} elapsed ({report.frames_sent:,} frames sent)"
                    break
                fuzzer.batch()
                now = time.monotonic()
                progress.update(
                    task,
                    completed=min(now - started, total)
                    if seconds is not None
                    else min(report.frames_sent, total),
                    frames=report.frames_sent,
                    rate=report.frames_per_second,
                    exceptions=len(report.exceptions),
                )
        except KeyboardInterrupt:
            interrupted = True
            ended = f"Ctrl-C ({report.frames_sent:,} frames sent)"
    console.print(_table(report))
    console.print(f"stopped by {ended}", markup=False, highlight=False)
    for text in report.exceptions[:3]:
        console.print(text, markup=False, highlight=False)
    for text in report.reference_disagreements:
        console.print(f"reference disagreement: {text}", markup=False, highlight=False)
    if report.failed:
        raise FuzzFailure(
            f"the decoder failed: {len(report.exceptions)} exceptions, {report.lost_intact} intact "
            f"frames lost, {report.over_bound} over bound, {len(report.reference_disagreements)} "
            f"reference disagreements; replay with --seed {seed}"
        )
    if interrupted:
        console.print(f"interrupted; replay with --seed {seed}")
        return 130
    console.print(f"no exceptions and no violations; replay with --seed {seed}")
    return 0
