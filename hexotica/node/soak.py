"""Fault campaigns: many simulated walks per fault setting, in parallel, and what they show.

Theory of operation
-------------------
A campaign is a list of :class:`Job` s, each one simulated walk (:class:`~hexotica.node.
simulation.RobotSim` on virtual time, so a job replays exactly from its seed). :func:`run_job`
is a plain top-level function of picklable arguments that returns a plain :class:`Outcome`, so
the same jobs run in this process (``workers=0``), in worker processes
(:class:`concurrent.futures.ProcessPoolExecutor`) or on a Dask distributed cluster
(``dask=ADDRESS``, the optional ``hexotica[dask]`` extra): :func:`run_jobs`.

No worker outlives the campaign: the workers ignore SIGINT (a Ctrl-C at the terminal reaches the
whole process group; the parent alone decides, so a second Ctrl-C cannot leave a worker dead
with the pool's lock held), and on Linux each asks the kernel to kill it should its parent die
(``PR_SET_PDEATHSIG``: SIGKILL of the parent included). Whatever ends :func:`run_jobs` early (an
exception, Ctrl-C, the SIGTERM a command turns into an exception) terminates the workers, waits
``WORKER_GRACE`` seconds for them, kills what is left, and only then lets the exception go on.
A Dask scheduler that does not answer is given ``DASK_CONNECT_TIMEOUT`` seconds
(:class:`CampaignError`).

Every setting is compared with the fault-free walk of the same seed and the same master policy
(gait, seconds, give-up silence, margin: every field of the job but the faults), whose distance
from the simulated feet is the baseline. :func:`summarise` reports per setting the distance
relative to it (median, 5th percentile), the walks aborted (a failure: exit 1 of
``hexotica walk``), the retries, and the exactly-once defects.

The exactly-once check (:func:`exactly_once`) compares two independent counts of one walk, both
keyed by the slave's address, the request's seq and the request itself:

- the master's (:class:`~hexotica.node.bus_master.MasterStats`): the transactions whose first
  copy it wrote (``sent``), and those the slave acknowledged (``acknowledged``: ACK, or
  SND_STATUS for REQ_STATUS; a NAK acknowledges nothing);
- the slave's (:class:`~hexotica.node.slave.SlaveStats` ``executions``): the requests it
  executed, not answering from its seq cache.

For every key, ``executed > sent`` is a command executed twice (or one the master never sent),
and ``executed < acknowledged`` is a command acknowledged and not executed (the master was told
"done" for something the slave never did: an ACK from a stale cache). ``executed`` between the
two is fine: a transaction the master gave up (or abandoned) may or may not have been executed.
A key recurs when a slave's seq wraps (every 256 requests to it), so the counts are compared,
not matched one to one: a double execution and a lost execution of the same (seq, request) in
one walk would cancel out. It takes two defects on one key, and any single one is reported.
"""

from __future__ import annotations

import contextlib
import importlib
import math
import os
import signal
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from hexotica.errors import HexoticaError
from hexotica.proto import Message
from hexotica.runtime.stats import percentile

#: examples of each kind of defect kept per walk
EXAMPLES = 5
#: seconds the workers of a campaign ended early get to exit after SIGTERM, before SIGKILL
WORKER_GRACE = 5.0
#: seconds :func:`run_jobs` tries to reach a Dask scheduler
DASK_CONNECT_TIMEOUT = 5.0
#: prctl(2) option: the signal a process gets when its parent dies (Linux)
_PR_SET_PDEATHSIG = 1


class CampaignError(HexoticaError):
    """A campaign could not run (the Dask scheduler did not answer)."""

Key = tuple[int, int, Message]


@dataclass(frozen=True)
class ExactlyOnce:
    """The exactly-once check of one walk (see the module docstring)."""

    #: transactions whose first copy the master wrote, and those acknowledged
    sent: int = 0
    acknowledged: int = 0
    executed: int = 0
    #: executions beyond the transactions sent (a command executed twice)
    double: int = 0
    #: acknowledged transactions the slave did not execute
    acknowledged_not_executed: int = 0
    #: executed but not acknowledged (given up, or abandoned): allowed
    executed_not_acknowledged: int = 0
    examples: tuple[str, ...] = ()

    @property
    def defects(self) -> int:
        return self.double + self.acknowledged_not_executed

    def __add__(self, other: ExactlyOnce) -> ExactlyOnce:
        return ExactlyOnce(
            self.sent + other.sent,
            self.acknowledged + other.acknowledged,
            self.executed + other.executed,
            self.double + other.double,
            self.acknowledged_not_executed + other.acknowledged_not_executed,
            self.executed_not_acknowledged + other.executed_not_acknowledged,
            (self.examples + other.examples)[:EXAMPLES],
        )


def exactly_once(
    sent: Mapping[Key, int],
    acknowledged: Mapping[Key, int],
    executions: Mapping[int, Mapping[tuple[int, Message], int]],
) -> ExactlyOnce:
    """Compare the master's counts with the slaves' (``executions`` by address)."""
    executed: Counter[Key] = Counter()
    for addr, counts in executions.items():
        for (seq, message), n in counts.items():
            executed[addr, seq, message] += n
    double = lost = extra = 0
    examples: list[str] = []
    for key in sorted(set(sent) | set(acknowledged) | set(executed), key=repr):
        s, a, e = sent.get(key, 0), acknowledged.get(key, 0), executed.get(key, 0)
        addr, seq, message = key
        if e > s:
            double += e - s
            examples.append(f"slave {addr} executed {message!r} seq {seq} {e} times, "
                            f"sent {s}")
        if e < a:
            lost += a - e
            examples.append(f"slave {addr} acknowledged {message!r} seq {seq} {a} times, "
                            f"executed {e}")
        extra += max(0, min(e, s) - a)
    return ExactlyOnce(
        sent=sum(sent.values()),
        acknowledged=sum(acknowledged.values()),
        executed=sum(executed.values()),
        double=double,
        acknowledged_not_executed=lost,
        executed_not_acknowledged=extra,
        examples=tuple(examples[:EXAMPLES]),
    )


@dataclass(frozen=True)
class Job:
    """One simulated walk of a campaign; the fields are :class:`~hexotica.node.simulation.
    WalkConfig`'s (``faults`` as ``hexotica walk --faults`` spells it; ``give_up`` None: the
    description's), and ``robot`` the description file (None: the packaged one)."""

    faults: str
    seed: int
    seconds: float = 20.0
    gait: str = "tripod"
    give_up: float | None = None
    margin: float | None = None  # None: the simulation's default (SIM_MARGIN)
    robot: str | None = None
    physics: str | None = None  # None: the kinematic joints; "mujoco"

    @property
    def policy(self) -> Job:
        """The job without its faults: the key of its fault-free baseline."""
        return replace(self, faults="")


@dataclass(frozen=True)
class Outcome:
    """What one walk showed (plain values: it crosses process and network boundaries)."""

    job: Job
    plant_distance_m: float
    distance_m: float
    failure: str | None
    steps: int
    transactions: int
    retries: int
    timeouts: int
    unreachable: int
    longest_silence_s: float
    reply_margin_s: float
    give_up_s: float
    check: ExactlyOnce
    wall_seconds: float

    @property
    def aborted(self) -> bool:
        return self.failure is not None


def run_job(job: Job) -> Outcome:
    """Walk ``job`` on virtual time in this process and check it (see the module docstring)."""
    from hexotica.control import description
    from hexotica.devices import BusFaults
    from hexotica.node.batch_walk import RobotSim, WalkConfig
    from hexotica.node.simulated import SIM_MARGIN
    from hexotica.runtime import run_virtual

    desc = description.load(job.robot)
    margin = SIM_MARGIN if job.margin is None else job.margin
    cfg = WalkConfig(gait=job.gait, seconds=job.seconds, seed=job.seed,
                     faults=BusFaults.parse(job.faults), give_up=job.give_up, margin=margin,
                     physics=job.physics)
    wall0 = time.perf_counter()
    result = run_virtual(RobotSim(desc, cfg).run())
    s, ms = result.summary(), result.master
    return Outcome(
        job=job,
        plant_distance_m=float(s["plant_distance_m"]),  # type: ignore[arg-type]
        distance_m=float(s["distance_m"]),  # type: ignore[arg-type]
        failure=result.failure,
        steps=int(s["steps"]),  # type: ignore[call-overload]
        transactions=ms.requests,
        retries=ms.retries,
        timeouts=ms.timeouts,
        unreachable=ms.unreachable,
        longest_silence_s=max((c.longest_silence for c in ms.per_slave.values()), default=0.0),
        reply_margin_s=margin,
        give_up_s=float(s["give_up_s"]),  # type: ignore[arg-type]
        check=exactly_once(ms.sent, ms.acknowledged, result.executions),
        wall_seconds=time.perf_counter() - wall0,
    )


def campaign(
    faults: Sequence[str], seeds: Iterable[int], **common: Any
) -> list[Job]:
    """The jobs of a campaign: every setting of ``faults`` and the fault-free baseline (first),
    for every seed; ``common`` are the other :class:`Job` fields."""
    settings = ["", *(f for f in faults if f.strip())]
    return [Job(faults=f, seed=seed, **common) for seed in seeds for f in dict.fromkeys(settings)]


def run_jobs(
    jobs: Sequence[Job],
    *,
    workers: int = 0,
    dask: str | None = None,
    progress: Callable[[Outcome], None] | None = None,
    run: Callable[[Job], Outcome] = run_job,
) -> list[Outcome]:
    """Run ``jobs``: in this process (``workers=0``), in ``workers`` worker processes, or on the
    Dask scheduler at ``dask``. ``progress`` is called with each outcome as it comes; the
    result is in the order of ``jobs``. An exception in a job propagates."""
    if workers < 0:
        raise ValueError(f"workers must not be negative, got {workers}")
    out: dict[int, Outcome] = {}

    def done(i: int, outcome: Outcome) -> None:
        out[i] = outcome
        if progress is not None:
            progress(outcome)

    if dask is not None:
        # the optional extra (hexotica[dask]); untyped, so held as Any
        dist: Any = importlib.import_module("distributed")
        try:
            client = dist.Client(dask, timeout=DASK_CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"cannot reach the Dask scheduler at {dask} (tried for "
                                f"{DASK_CONNECT_TIMEOUT:g} s): {exc}") from None
        with client:
            futures = client.map(run, list(jobs), pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            for fut in dist.as_completed(futures):
                done(index[fut.key], fut.result())
    elif workers == 0:
        for i, job in enumerate(jobs):
            done(i, run(job))
    else:
        pool = ProcessPoolExecutor(max_workers=workers, initializer=_worker_start,
                                   initargs=(os.getpid(),))
        try:
            pending = {pool.submit(run, job): i for i, job in enumerate(jobs)}
            for fut in as_completed(pending):
                done(pending[fut], fut.result())
        except BaseException:
            _end_workers(pool)
            raise
        pool.shutdown(wait=True)
    return [out[i] for i in range(len(jobs))]


def _worker_start(parent: int) -> None:
    """In each worker, first: the parent alone handles Ctrl-C, SIGTERM ends the worker at once
    (not a handler inherited from a forking parent), and (on Linux) the worker dies with its
    parent, however the parent dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform == "linux":
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # it died before the prctl took hold
        os._exit(1)


def _end_workers(pool: ProcessPoolExecutor) -> None:
    """Terminate ``pool``'s workers now, then kill those left after ``WORKER_GRACE`` seconds;
    a second Ctrl-C meanwhile is ignored (the workers must not be left behind)."""
    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread: no second Ctrl-C reaches us here
        previous = None
    try:
        procs = list(pool._processes.values())  # (no public handle on the workers)
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            with contextlib.suppress(OSError):
                proc.terminate()
        deadline = time.monotonic() + WORKER_GRACE
        for proc in procs:
            proc.join(max(0.0, deadline - time.monotonic()))
        for proc in procs:
            if proc.is_alive():
                with contextlib.suppress(OSError):
                    proc.kill()
                proc.join(1.0)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


@dataclass
class SettingReport:
    """One fault setting of a campaign (distances relative to the same seeds' baselines)."""

    faults: str
    walks: int
    median_relative: float
    p5_relative: float
    aborted: int
    retries_median: float
    retries_total: int
    longest_silence_s: float
    check: ExactlyOnce
    relative: list[float] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)

    def as_json(self) -> dict[str, Any]:
        doc = asdict(self)
        doc["check"] = {**asdict(self.check), "defects": self.check.defects}
        doc["failures"] = self.failures[:EXAMPLES]
        return doc


def summarise(outcomes: Sequence[Outcome]) -> list[SettingReport]:
    """Per fault setting (in the order they first appear), against each walk's baseline: the
    fault-free outcome of the same :attr:`Job.policy` (absent: the relative distance is nan)."""
    base = {o.job.policy: o.plant_distance_m for o in outcomes if o.job.faults == ""}
    groups: dict[str, list[Outcome]] = {}
    for o in outcomes:
        groups.setdefault(o.job.faults, []).append(o)
    reports = []
    for faults, group in groups.items():
        rel = []
        for o in group:
            b = base.get(o.job.policy)
            rel.append(o.plant_distance_m / b if b else math.nan)
        retries = [o.retries for o in group]
        check = sum((o.check for o in group), ExactlyOnce())
        reports.append(SettingReport(
            faults=faults or "none",
            walks=len(group),
            median_relative=percentile(rel, 50),
            p5_relative=percentile(rel, 5),
            aborted=sum(o.aborted for o in group),
            retries_median=percentile(retries, 50),
            retries_total=sum(retries),
            longest_silence_s=max(o.longest_silence_s for o in group),
            check=check,
            relative=rel,
            failures=[f"seed {o.job.seed}: {o.failure}" for o in group if o.failure],
        ))
    return reports


__all__ = [
    "CampaignError",
    "ExactlyOnce",
    "Job",
    "Key",
    "Outcome",
    "SettingReport",
    "campaign",
    "exactly_once",
    "percentile",
    "run_job",
    "run_jobs",
    "summarise",
]
