"""Seeds of the simulation's random streams, derived, never collided.

Theory of operation
-------------------
A simulated run draws from several random streams: each joint's pot noise, the line's faults,
the master's first sequence number. Each gets a ``random.Random`` of its own, seeded from the
run's one seed and the stream's place in the robot: its kind, the slave's bus address, the
local leg and the joint. :func:`derive` hashes that whole key (BLAKE2b, 64 bits), so two
streams share a seed only if their keys are equal, never because two sums happen to agree
(``seed * 1000 + leg * 10 + joint`` gave every slave's leg 0 the same pot noise). The hash is
stable across Python versions and platforms (unlike ``hash()``), so a seed replays exactly
everywhere.
"""

from __future__ import annotations

import hashlib
import random

__all__ = ["derive", "stream"]

#: the kinds of stream a simulation draws (any other name is refused: a typo would collide
#: silently with nothing and replay as another run)
KINDS = frozenset({"pot", "bus", "seq"})


def derive(seed: int, kind: str, slave: int = 0, leg: int = 0, joint: int = 0) -> int:
    """The 64-bit seed of the ``kind`` stream of run ``seed`` at (``slave`` address, local
    ``leg``, ``joint``); 0 where the stream has no such place (the line has no leg)."""
    if kind not in KINDS:
        raise ValueError(f"unknown random stream {kind!r}; one of {sorted(KINDS)}")
    key = f"hexotica:{kind}:{int(seed)}:{int(slave)}:{int(leg)}:{int(joint)}".encode()
    return int.from_bytes(hashlib.blake2b(key, digest_size=8).digest(), "big")


def stream(seed: int, kind: str, slave: int = 0, leg: int = 0, joint: int = 0) -> random.Random:
    """A ``random.Random`` of its own for that stream (:func:`derive`)."""
    return random.Random(derive(seed, kind, slave, leg, joint))
