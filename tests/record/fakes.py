"""A stand-in for hexotica.Robot's feeds: made-up snapshots and transactions at 50 Hz, every
field varied, so the recorder and reader can be checked field by field."""

from __future__ import annotations

import asyncio
import math
import random
from collections.abc import AsyncIterator
from typing import Generic, TypeVar

from hexotica.control import description
from hexotica.control.body import Pose, Twist, hip
from hexotica.control.description import RobotDescription
from hexotica.control.posing import BodyPose
from hexotica.node.telemetry import (
    BusFigures,
    JointSample,
    LegPhase,
    LegSnapshot,
    SimTruth,
    Snapshot,
    Transaction,
)
from hexotica.proto import (
    Ack,
    Dirn,
    ErrorCode,
    ErrorRecord,
    Instruction,
    Invalid,
    MoveLeg,
    Nak,
    NakReason,
    Quit,
    ReqStatus,
    Severity,
    SndStatus,
    StopLeg,
)
from hexotica.record.names import JOINTS, leg_id

T = TypeVar("T")
LEG_NAMES = ("FRONT RIGHT", "FRONT LEFT", "MID RIGHT", "MID LEFT", "REAR RIGHT", "REAR LEFT")


def _vec(rng: random.Random) -> tuple[float, float, float]:
    return (rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.0))


def make_snapshot(rng: random.Random, t: float, desc: RobotDescription, *, sim: bool = True,
                  error_leg: int | None = None) -> Snapshot:
    legs = tuple(
        LegSnapshot(
            name=name, slave=1 + i // 2, leg=i % 2, via=rng.choice([None, 0, 1, 2, 3]),
            phase=rng.choice(list(LegPhase)), in_position=rng.random() < 0.5,
            alpha=rng.uniform(-3, 3), speed=rng.randint(0, 255),
            error=(ErrorRecord(int(ErrorCode.POS_OUT_OF_RNG), i % 2, 1, Severity.STOP, True)
                   if i == error_leg else ErrorRecord.NONE),
            enabled=rng.random() < 0.9)
        for i, name in enumerate(LEG_NAMES))
    truth = None
    if sim:
        truth = SimTruth(
            pose=Pose(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi)),
            feet=tuple(_vec(rng) for _ in LEG_NAMES),
            on_ground=tuple(rng.random() < 0.5 for _ in LEG_NAMES),
            joints=tuple(JointSample(f"{name} {j}", rng.uniform(-1, 1), rng.uniform(-1, 1),
                                     rng.uniform(-3, 3), rng.randint(0, 255))
                         for name in LEG_NAMES for j in JOINTS),
            stability_margin=rng.uniform(-0.01, 0.05))
    return Snapshot(
        t=t, gait=rng.choice(["tripod", "ripple"]), walking=rng.random() < 0.8,
        command=Twist(rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-1, 1)),
        speed=rng.uniform(10, 80), steps=rng.randint(0, 1000), cycles=rng.randint(0, 500),
        pose=Pose(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi)),
        legs=legs, hips=tuple(hip(desc, leg_id(n)) for n in LEG_NAMES),
        feet_commanded=tuple(_vec(rng) for _ in LEG_NAMES),
        bus=BusFigures(rng.randint(0, 10**6), rng.randint(0, 10**6), rng.randint(0, 10**6),
                       rng.randint(0, 10**6), rng.randint(0, 10**6), rng.randint(0, 10**6),
                       rng.randint(0, 10**6), rng.choice([None, rng.uniform(0, 5)]),
                       rng.choice([None, rng.uniform(0, 5)])),
        lateness_p99_ms=rng.choice([None, rng.uniform(0, 2)]), sim=truth,
        # posed in every other snapshot (drawn from what is drawn already: the rest is as was)
        body_pose=None if legs[0].speed % 2 else BodyPose(
            legs[1].alpha / 300, legs[2].alpha / 300, 0.0, legs[3].alpha / 100))


def make_transaction(rng: random.Random, t: float) -> Transaction:
    addr = rng.randint(1, 3)
    kind = rng.randrange(7)
    if kind == 0:
        return Transaction(t, addr, MoveLeg(1, 2, 100), Ack(Instruction.MOVE_LEG), 1, 0.0021)
    if kind == 1:
        err = ErrorRecord(int(ErrorCode.MTR_SPD_LTD), 0, 2, Severity.WARNING, True)
        return Transaction(t, addr, ReqStatus(0), SndStatus(0, 3, True, False, err), 2, 0.004)
    if kind == 2:
        return Transaction(t, addr, Dirn(0, rng.uniform(-3, 3)), None, 3, math.nan)
    if kind == 3:
        return Transaction(t, 0, StopLeg(255), None, 1, math.nan)
    if kind == 4:
        return Transaction(t, addr, MoveLeg(9, 0, 5), Nak(1, NakReason.NO_SUCH_LEG), 1, 0.003)
    if kind == 5:
        return Transaction(t, addr, ReqStatus(1),
                           Invalid(0x42, NakReason.UNKNOWN_INSTRUCTION), 1, 0.002)
    return Transaction(t, 0, Quit(), None, 1, math.nan)


class _Feed(Generic[T]):
    def __init__(self) -> None:
        self.queues: list[asyncio.Queue[T | None]] = []

    def subscribe(self, size: int) -> AsyncIterator[T]:
        q: asyncio.Queue[T | None] = asyncio.Queue(size)
        self.queues.append(q)

        async def it() -> AsyncIterator[T]:
            while (v := await q.get()) is not None:
                yield v

        return it()

    def put(self, v: T | None) -> None:
        for q in self.queues:
            if v is None or not q.full():
                q.put_nowait(v)


class FakeRobot:
    """Produces a snapshot every 20 ms and ``per_tick`` transactions between them."""

    def __init__(self, seed: int = 0, *, sim: bool = True, per_tick: int = 4) -> None:
        self.desc = description.load()
        self.rng = random.Random(seed)
        self.sim = sim
        self.per_tick = per_tick
        self.produced: list[Snapshot] = []
        self.transactions_made: list[Transaction] = []
        self._snap = _Feed[Snapshot]()
        self._tx = _Feed[Transaction]()
        self._t0 = asyncio.get_running_loop().time()

    @property
    def now(self) -> float:
        return asyncio.get_running_loop().time() - self._t0

    def telemetry(self) -> AsyncIterator[Snapshot]:
        return self._snap.subscribe(64)

    def transactions(self) -> AsyncIterator[Transaction]:
        return self._tx.subscribe(1024)

    @property
    def stats(self) -> BusFigures:
        return BusFigures(requests=len(self.transactions_made))

    def snapshot(self) -> Snapshot:
        self.asked = make_snapshot(self.rng, self.now, self.desc, sim=self.sim)
        return self.asked

    async def run(self, ticks: int) -> None:
        for i in range(ticks):
            await asyncio.sleep(0.02)
            for _ in range(self.per_tick):
                tx = make_transaction(self.rng, self.now)
                self.transactions_made.append(tx)
                self._tx.put(tx)
            s = make_snapshot(self.rng, self.now, self.desc, sim=self.sim,
                              error_leg=2 if 10 <= i < 20 else None)
            self.produced.append(s)
            self._snap.put(s)

    def close(self) -> None:
        self._snap.put(None)
        self._tx.put(None)
