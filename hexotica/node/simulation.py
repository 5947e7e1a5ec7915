"""The whole robot in one process: a simulated bus, the slaves, the master and a gait.

Theory of operation
-------------------
Everything the real robot would run on separate processors runs here in one event loop,
talking only through the bytes of one :class:`~hexotica.devices.SimBus` line at the robot
description's baud rate:

- one :func:`~hexotica.node.slave.simulated_slave` per ``[[slaves]]`` entry, each with its
  legs' trajectory (100 Hz) and PD (1 kHz) tasks over simulated joints;
- the master: a :class:`~hexotica.node.bus_master.BusMaster` on its own drop, the six
  :class:`~hexotica.control.leg_info.LegInfo` proxies (:class:`~hexotica.control.leg_info.
  RemoteLegs`), DIRN sent to every slave, then the gait's handler as a
  :class:`~hexotica.runtime.FixedRateTask` (50 Hz);
- an observer task (50 Hz) that records what no master could see: the feet's true positions
  (forward kinematics of the simulated joints' angles) and every error a slave latches.

Time is the loop's, so on a virtual loop (the default of ``hexotica walk``) the walk runs as fast
as the CPU allows and a seed replays exactly: the pots' noise, the bus faults and the master's
first sequence number all derive from it.

At the end the gait is stopped (STOP_LEG broadcast), every leg's status is asked once (the
master's view of what is latched), and QUIT is broadcast; the slaves return from ``serve``.
A :class:`~hexotica.control.gait.StepTimeout` or a :class:`~hexotica.control.leg_info.LegFault`
ends the walk early; it is kept in :attr:`WalkResult.failure` and the robot is stopped the same
way.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from hexotica.control import ripple, tripod
from hexotica.control.description import RobotDescription, Side
from hexotica.control.gait import GaitBase, Paths
from hexotica.control.kinematics import LegKinematics
from hexotica.control.latch import display
from hexotica.control.leg_info import LegFault, RemoteLegs
from hexotica.control.ripple import Ripple
from hexotica.control.tripod import Tripod
from hexotica.devices import BusFaults, BusStats, SimBus, SimJoint
from hexotica.errors import HexoticaError
from hexotica.node.bus_master import BusMaster, MasterStats
from hexotica.node.slave import SlaveNode, simulated_slave
from hexotica.proto import ErrorRecord, Severity
from hexotica.runtime import FixedRateTask

GAITS: dict[str, type[Tripod] | type[Ripple]] = {"tripod": Tripod, "ripple": Ripple}
#: the stance (body) speed each gait walks at unless told otherwise, mm/s
DEFAULT_SPEED = {"tripod": tripod.DEFAULT_SPEED, "ripple": ripple.DEFAULT_SPEED}


@dataclass(frozen=True)
class WalkConfig:
    """What to walk: gait, simulated seconds, direction (rad), stance speed (mm/s), seed."""

    gait: str = "tripod"
    seconds: float = 10.0
    alpha: float = 0.0
    speed: float | None = None  # None: DEFAULT_SPEED[gait]
    seed: int = 0
    faults: BusFaults = field(default_factory=BusFaults)
    handler_hz: float = 50.0
    observe_hz: float = 50.0

    @property
    def stance_speed(self) -> float:
        return DEFAULT_SPEED[self.gait] if self.speed is None else self.speed


@dataclass
class Observation:
    """The observer's samples: times, and per leg the true foot position (leg frame, m)."""

    t: list[float] = field(default_factory=list)
    feet: list[list[tuple[float, float, float]]] = field(default_factory=list)
    #: errors the slaves latched, as they appeared: (time, leg name, record)
    errors: list[tuple[float, str, ErrorRecord]] = field(default_factory=list)


@dataclass
class WalkResult:
    """Everything a walk produced; :meth:`summary` is the part that replays exactly. Times
    count from the start of the walk, whatever the loop's clock."""

    config: WalkConfig
    desc: RobotDescription
    gait: GaitBase
    sim_seconds: float
    wall_seconds: float
    bus: BusStats
    master: MasterStats
    observation: Observation
    warnings: int  # WARNINGs the master heard in SND_STATUS
    recoveries: int  # moves LegInfo re-sent because a slave had lost them
    latched_at_end: list[tuple[str, ErrorRecord]]
    failure: str | None = None

    def __repr__(self) -> str:
        # Short on purpose: the generated repr of every sample ran to hundreds of KB, and
        # asyncio formats it (twice, in Python 3.11) when run_virtual hands the result back.
        outcome = "walked" if self.failure is None else f"failed: {self.failure}"
        return (f"<WalkResult {self.config.gait} seed {self.config.seed}: "
                f"{self.sim_seconds:.2f} s simulated, {self.gait.steps} steps, "
                f"{len(self.observation.t)} samples, {outcome}>")

    @property
    def names(self) -> list[str]:
        return self.gait.log.names

    @property
    def stroke(self) -> float:
        """The stance stroke, via 0 to via 1 (m)."""
        return math.dist(self.desc.leg.via_points[0], self.desc.leg.via_points[1])

    @property
    def distance(self) -> float:
        """Odometry from the stance strokes the master commanded and saw completed (m)."""
        return self.gait.log.odometry(self.stroke, self.sim_seconds)

    def plant_distance(self) -> float:
        """The same rigid-body estimate from the simulated feet (see :meth:`plant_series`)."""
        series = self.plant_series()
        return series[-1][1] if series else 0.0

    def plant_series(self) -> list[tuple[float, float]]:
        """``(time, distance so far)`` from the simulated feet: between two samples the body
        moves against the mean displacement of the feet on the ground in both (m, along the
        direction alpha). A check on :attr:`distance`, which only knows what the master saw."""
        obs, alpha = self.observation, self.config.alpha
        ground = min(p[2] for p in self.desc.leg.via_points) + 0.002
        ux, uy = -math.sin(alpha), math.cos(alpha)  # body frame: X right, Y forward
        signs = [1.0 if name.endswith(Side.RIGHT.value) else -1.0 for name in self.names]
        dist = 0.0
        out = [(obs.t[0], 0.0)] if obs.t else []
        for k in range(1, len(obs.t)):
            moves = [
                (sx * (b[0] - a[0]), b[1] - a[1])
                for sx, a, b in zip(signs, obs.feet[k - 1], obs.feet[k], strict=True)
                if a[2] < ground and b[2] < ground
            ]
            if moves:
                mx = sum(m[0] for m in moves) / len(moves)
                my = sum(m[1] for m in moves) / len(moves)
                dist -= mx * ux + my * uy
            out.append((obs.t[k], dist))
        return out

    def summary(self) -> dict[str, object]:
        """The walk's figures, JSON-ready; same seed, same summary (wall time apart)."""
        bus, ms, g = self.bus, self.master, self.gait
        return {
            "gait": g.name,
            "seed": self.config.seed,
            "alpha_rad": self.config.alpha,
            "stance_speed_mm_s": self.config.stance_speed,
            "faults": str(self.config.faults),
            "sim_seconds": round(self.sim_seconds, 6),
            "handler_calls": g.calls,
            "steps": g.steps,
            "cycles": g.cycles,
            "distance_m": round(self.distance, 6),
            "plant_distance_m": round(self.plant_distance(), 6),
            "bus_utilisation": round(bus.utilisation, 6),
            "bus_bytes": bus.bytes_sent,
            "bus_frames": bus.frames,
            "collisions": bus.collisions,
            "collided_bytes": bus.collided_bytes,
            "transactions": ms.requests,
            "broadcasts": ms.broadcasts,
            "retries": ms.retries,
            "timeouts": ms.timeouts,
            "unreachable": ms.unreachable,
            "naks": ms.naks,
            "rtt_p50_ms": _ms(ms.rtt(50)),
            "rtt_p99_ms": _ms(ms.rtt(99)),
            "warnings_heard": self.warnings,
            "recoveries": self.recoveries,
            "stop_errors_resumed": len(g.faults),
            "errors_latched": [
                {"t": round(t, 4), "leg": name, "error": display(rec)}
                for t, name, rec in self.observation.errors
            ],
            "latched_at_end": [
                {"leg": name, "error": display(rec)} for name, rec in self.latched_at_end
            ],
            "failure": self.failure,
        }


def _ms(seconds: float) -> float | None:
    return None if math.isnan(seconds) else round(seconds * 1000.0, 4)


class RobotSim:
    """The whole robot on the running loop (see the module docstring)."""

    def __init__(self, desc: RobotDescription, config: WalkConfig) -> None:
        if config.gait not in GAITS:
            raise ValueError(f"unknown gait {config.gait!r}; one of {', '.join(GAITS)}")
        self.desc = desc
        self.config = config
        self.observation = Observation()
        self.gait: GaitBase | None = None
        self.bus: SimBus | None = None
        #: the simulated joints by leg, in the master's leg order (for fault injection)
        self.joints: list[list[SimJoint]] = []
        self._nodes: list[SlaveNode] = []
        self._kin = LegKinematics(desc.leg.geometry)
        self._last_error: list[tuple[int, int]] = []
        self._t0 = 0.0

    @property
    def now(self) -> float:
        return asyncio.get_running_loop().time()

    @property
    def elapsed(self) -> float:
        """Loop seconds since the walk began (every time in the result counts from there)."""
        return self.now - self._t0

    async def run(self, progress: Callable[[RobotSim], None] | None = None) -> WalkResult:
        """Walk for ``config.seconds`` of loop time; ``progress(self)`` is called at 10 Hz."""
        cfg, desc = self.config, self.desc
        wall0 = time.perf_counter()
        loop = asyncio.get_running_loop()
        self._t0 = t0 = loop.time()
        self.bus = bus = SimBus(desc.baud, faults=cfg.faults, rng=random.Random(cfg.seed))
        for spec in desc.slaves:
            node, joints = simulated_slave(
                bus.attach(f"slave{spec.address}"), desc, spec.address, seed=cfg.seed
            )
            self._nodes.append(node)
            self.joints += joints
        # the master must expect the slaves' turnaround, or a slow one (bus.turnaround) misses
        # every deadline
        master = BusMaster(bus.attach("master"), baud=desc.baud, seq_start=cfg.seed % 256,
                           turnaround=desc.turnaround_s(desc.baud))
        legs = RemoteLegs(master, desc)
        names = [f"{leg.module.value} {leg.side.value}" for leg in legs]
        self._last_error = [(0, 0)] * len(names)
        serving = [asyncio.create_task(n.serve(), name=f"slave {n.address}") for n in self._nodes]
        master.start()
        gait_cls = GAITS[cfg.gait]
        self.gait = gait = gait_cls(
            list(legs), cfg.stance_speed, paths=Paths.of(desc.leg.via_points)
        )
        handler = FixedRateTask(gait.handler, cfg.handler_hz, name=f"{cfg.gait}_handler")
        observer = FixedRateTask(lambda: self._observe(names), cfg.observe_hz, name="observer")
        ticker = FixedRateTask(lambda: progress(self) if progress else None, 10.0, name="progress")
        failure: str | None = None
        latched: list[tuple[str, ErrorRecord]] = []
        tasks: list[asyncio.Task[None]] = []
        try:
            tasks = [observer.start(), ticker.start()]
            try:
                await legs.dirn(cfg.alpha)
            except HexoticaError as err:
                # a slave unreachable during setup fails the walk like one during it: the
                # caller still gets the summary and the picture
                failure = str(err)
            if failure is None:
                walking = handler.start()
                tasks.append(walking)
                left = max(0.0, t0 + cfg.seconds - loop.time())
                done, _ = await asyncio.wait([walking], timeout=left)
                exc = walking.exception() if walking in done else None
                if exc is not None:
                    if not isinstance(exc, HexoticaError):
                        raise exc
                    failure = str(exc)
                handler.stop()
                await asyncio.gather(walking, return_exceptions=True)
            if failure is None and gait.steps == 0:
                # nothing went wrong that anyone reported, yet the robot did not walk
                failure = (f"no step completed in {loop.time() - t0:.2f} s (one {gait.name} "
                           f"phase takes about {gait.nominal_phase:.2f} s at this speed)")
            sim_end = loop.time()
            await legs.stop_all()
            for leg, name in zip(legs, names, strict=True):
                with contextlib.suppress(LegFault):
                    st = await leg.status()
                    if st.error.severity != Severity.NONE:
                        latched.append((name, st.error))
            await legs.quit_all()
            await asyncio.wait(serving, timeout=1.0)
        finally:
            observer.stop()
            ticker.stop()
            for t in [*tasks, *serving]:
                t.cancel()
            await asyncio.gather(*tasks, *serving, return_exceptions=True)
            await master.close()
            bus.close()
        gait.log.rebase(t0)
        gait.faults = [(t - t0, name, rec) for t, name, rec in gait.faults]
        return WalkResult(
            config=cfg,
            desc=desc,
            gait=gait,
            sim_seconds=sim_end - t0,
            wall_seconds=time.perf_counter() - wall0,
            bus=bus.stats,
            master=master.stats,
            observation=self.observation,
            warnings=sum(leg.warnings for leg in legs),
            recoveries=sum(leg.recoveries for leg in legs),
            latched_at_end=latched,
            failure=failure,
        )

    def _observe(self, names: list[str]) -> None:
        obs = self.observation
        obs.t.append(self.elapsed)
        obs.feet.append([self._kin.forward(*(j.angle for j in leg)) for leg in self.joints])
        i = 0
        for node in self._nodes:
            for leg in node.legs:
                rec = leg.errors.record
                key = (rec.num, int(rec.severity))
                if rec.severity != Severity.NONE and key != self._last_error[i]:
                    obs.errors.append((self.elapsed, names[i], rec))
                self._last_error[i] = key
                i += 1
