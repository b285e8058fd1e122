"""Helpers shared by the bench scripts: load, CPU accounting and the CPU share of one process.

The machine may be shared: the load average, and how much CPU one busy process gets per wall
second right now, are printed beside every timing so that a slow number can be read.
"""
from __future__ import annotations

import os
import resource
import time


def load() -> str:
    """``load average 1.23 1.10 0.98`` (1, 5, 15 min)."""
    return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def cpu() -> tuple[float, float]:
    """CPU seconds of this process and of its finished (reaped) children, e.g. a LocalCluster's workers."""
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time(), ch.ru_utime + ch.ru_stime


def cpu_share(seconds: float = 1.0) -> float:
    """CPU seconds per wall second a busy process gets now (1.0 on an idle core). On a machine
    whose share is capped, two worker processes may together get no more than one."""
    t0, c0 = time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        sum(range(10000))
    return (time.process_time() - c0) / (time.perf_counter() - t0)
