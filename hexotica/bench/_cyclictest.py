"""cyclictest (Debian's rt-tests), run as the C reference for this machine's wake-up latency."""

from __future__ import annotations

import re
import resource
import shutil
import subprocess
import time

import numpy as np

from hexotica.bench._jitter_samples import BenchError, Floats, Result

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


def run_cyclictest(rate: float, seconds: float, fifo: int | None) -> Result | None:
    exe = shutil.which("cyclictest")
    if exe is None:
        return None
    period_us = max(1, round(1e6 / rate))
    loops = max(2, round(rate * seconds))
    cmd = [exe, "-m", "-q", "-t1", f"-i{period_us}", f"-l{loops}", "-h10000"]
    if fifo is not None:
        cmd.append(f"-p{fifo}")
    before, wall0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=3 * seconds + 30)
    if proc.returncode != 0 and "-m" in cmd:  # mlockall needs privileges: try without
        cmd.remove("-m")
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=3 * seconds + 30)
    if proc.returncode != 0:
        raise BenchError(f"cyclictest failed ({proc.returncode}): {proc.stderr.strip()[:200]}")
    after, wall = resource.getrusage(resource.RUSAGE_CHILDREN), time.monotonic() - wall0
    cpu = (after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime) / wall
    samples, _ = parse_cyclictest(proc.stdout)
    return Result("cyclictest", samples, None, None, cpu, "C reference (rt-tests)")
