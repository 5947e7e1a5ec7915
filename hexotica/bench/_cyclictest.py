"""cyclictest (Debian's rt-tests), run as the C reference for this machine's wake-up latency."""

from __future__ import annotations

import re
import resource
import shutil
import subprocess
import time

import numpy as np

from hexotica.bench._jitter_samples import BenchError, Floats, Slice

_HIST_LINE = re.compile(r"^(\d+)\s+(\d+)\s*$")


def parse_cyclictest(output: str) -> tuple[Floats, float]:
    """Samples (seconds, 1 us resolution) from ``cyclictest -q -h MAX`` output, and its max.

    Overflows (latencies beyond the histogram) are counted at the reported maximum, an upper
    bound, so percentiles above the histogram's range read high, never low.
    """
    buckets, counts = [], []
    max_us = overflows = 0
    for line in output.splitlines():
        if m := _HIST_LINE.match(line):
            buckets.append(int(m[1]))
            counts.append(int(m[2]))
        elif line.startswith("# Max Latencies:"):
            max_us = max(int(v) for v in line.split(":")[1].split())
        elif line.startswith("# Histogram Overflows:"):
            overflows = sum(int(v) for v in line.split(":")[1].split())
    if not buckets or sum(counts) + overflows == 0:
        raise BenchError("cyclictest printed no histogram")
    samples = np.repeat(np.array(buckets, dtype=np.float64), counts)
    samples = np.concatenate((samples, np.full(overflows, float(max_us))))
    return samples * 1e-6, max_us * 1e-6


class Cyclictest:
    """cyclictest as a slice runner: one short invocation per slice of the jitter schedule.

    Whether ``mlockall`` (``-m``) is allowed is found out once, on the first slice, and
    remembered: retrying it on every slice would add a failing process to each.
    """

    def __init__(self, exe: str) -> None:
        self.exe = exe
        self.mlock = True

    def __call__(self, rate: float, ticks: int, fifo: int | None) -> Slice:
        period_us = max(1, round(1e6 / rate))
        cmd = [self.exe, "-q", "-t1", f"-i{period_us}", f"-l{max(2, ticks)}", "-h10000"]
        if fifo is not None:
            cmd.append(f"-p{fifo}")
        timeout = 3 * ticks / rate + 30
        before, wall0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.monotonic()
        proc = None
        if self.mlock:
            locked = [cmd[0], "-m", *cmd[1:]]
            proc = subprocess.run(locked, capture_output=True, text=True, timeout=timeout)
            self.mlock = proc.returncode == 0  # mlockall needs privileges: go on without
        if proc is None or proc.returncode != 0:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        if proc.returncode != 0:
            raise BenchError(f"cyclictest failed ({proc.returncode}): {proc.stderr.strip()[:200]}")
        after, wall = resource.getrusage(resource.RUSAGE_CHILDREN), time.monotonic() - wall0
        cpu_s = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
        samples, _ = parse_cyclictest(proc.stdout)
        return Slice(samples, None, (ticks - 1) / rate, None, cpu_s, wall)


def find_cyclictest() -> Cyclictest | None:
    """The cyclictest on ``PATH`` as a slice runner, or None if it is not installed."""
    exe = shutil.which("cyclictest")
    return None if exe is None else Cyclictest(exe)
