"""Fault rates and statistics of the simulated bus (:class:`~hexotica.devices.SimBus`).

:class:`BusFaults` is also the ``--faults NAME=VALUE,...`` syntax of ``hexotica bus``.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field, fields

#: garbage bursts per second at most: more than a 4 Mbaud line can carry (about 89,000 bursts
#: of 1..8 bytes a second back to back); each burst is one timer callback of the bus
MAX_GARBAGE = 100_000.0


@dataclass(frozen=True)
class BusFaults:
    """Fault injection rates; all zero is a perfect line."""

    #: probability that a data bit is flipped (line noise)
    ber: float = 0.0
    #: probability that a byte vanishes from the line (framing error, overrun)
    drop: float = 0.0
    #: garbage bursts per second (Poisson), of 1..garbage_len random bytes
    garbage: float = 0.0
    garbage_len: int = 8
    #: added delivery latency, s, plus a uniform jitter in [0, jitter)
    latency: float = 0.0
    jitter: float = 0.0
    #: times per second that each drop goes silent (Poisson), for silence_time s on average
    silence: float = 0.0
    silence_time: float = 1.0

    def __post_init__(self) -> None:
        # NaN fails every comparison, so each check says what passes; an infinite rate or delay
        # would stop the line's virtual time (garbage=inf: a burst every 0 s, forever)
        for name in ("ber", "drop"):
            if not 0.0 <= (v := getattr(self, name)) <= 1.0:
                raise ValueError(f"fault {name} must be a probability 0..1, got {v}")
        for name in ("garbage", "latency", "jitter", "silence"):
            if not 0.0 <= (v := getattr(self, name)) < math.inf:
                raise ValueError(f"fault {name} must be finite and >= 0, got {v}")
        if self.garbage > MAX_GARBAGE:
            raise ValueError(f"fault garbage must be finite and at most {MAX_GARBAGE:g} bursts/s "
                             f"(more than a 4 Mbaud line carries), got {self.garbage:g}")
        if self.garbage_len < 1:
            raise ValueError(f"fault garbage_len must be >= 1, got {self.garbage_len}")
        if not 0 < self.silence_time < math.inf:
            raise ValueError(f"fault silence_time must be finite and > 0, got {self.silence_time}")

    @classmethod
    def parse(cls, text: str) -> BusFaults:
        """``"ber=1e-5,drop=1e-4,garbage=2,latency=0.002"`` -> BusFaults; ValueError if bad."""
        known = {f.name: f.type for f in fields(cls)}
        values: dict[str, float | int] = {}
        for item in filter(None, (part.strip() for part in text.split(","))):
            name, sep, raw = item.partition("=")
            name = name.strip()
            if not sep or name not in known:
                raise ValueError(
                    f"bad fault {item!r}: expected NAME=VALUE, NAME one of {', '.join(known)}")
            try:
                values[name] = int(raw) if name == "garbage_len" else float(raw)
            except ValueError:
                raise ValueError(f"bad fault {item!r}: {raw.strip()!r} is not a number") from None
        return cls(**values)  # type: ignore[arg-type]

    def __str__(self) -> str:
        parts = [f"{f.name}={getattr(self, f.name):g}" for f in fields(self)
                 if getattr(self, f.name) != f.default]
        return ",".join(parts) or "none"


@dataclass
class BusStats:
    """What happened on the line. ``frames`` counts delimiters (two per frame)."""

    #: bytes that drops wrote (silenced ones included) and 0x00 delimiters among them
    bytes_sent: int = 0
    delimiters: int = 0
    #: bytes put into drops' receive buffers (one count per receiving drop)
    bytes_delivered: int = 0
    #: seconds the line was driven, and seconds since the bus started
    busy_time: float = 0.0
    elapsed: float = 0.0
    #: overlapping bursts of two senders, and the bytes garbled by them (both sides)
    collisions: int = 0
    collided_bytes: int = 0
    #: injected faults
    bit_errors: int = 0
    dropped_bytes: int = 0
    garbage_bursts: int = 0
    garbage_bytes: int = 0
    #: times a burst came while the line already had GARBAGE_BACKLOG of noise queued: it is
    #: absorbed (a noisier line, not a longer queue), and so is every arrival until the backlog
    #: falls below the bound (skipped at once, not counted one by one)
    garbage_absorbed: int = 0
    silences: int = 0
    silenced_bytes: int = 0
    #: bytes per drop name, as written
    sent_by: dict[str, int] = field(default_factory=dict)

    @property
    def frames(self) -> int:
        return self.delimiters // 2

    @property
    def utilisation(self) -> float:
        """Fraction of the elapsed time that the line was driven."""
        return self.busy_time / self.elapsed if self.elapsed > 0 else 0.0


def geometric_skip(rng: random.Random, p: float) -> int:
    """Trials before the next success of probability ``p`` (geometric); huge when p is 0."""
    if p <= 0.0:
        return 1 << 62
    if p >= 1.0:
        return 0
    return int(math.log(1.0 - rng.random()) / math.log(1.0 - p))
