"""Cores per worker process: a run with several worker processes gives each its share of the cores.

torch's OpenMP pool starts one thread per core in every process that loads it,
and its threads spin while they wait, so W such processes on the same cores
slow each other far more than W times (two benchmark workers of `sp-pp` on 2
cores: 0.46 s per decision against 0.09 s with one thread each, the same
plans). A worker process calls share_cores before it loads torch; a user's
OMP_NUM_THREADS is kept.
"""
from __future__ import annotations

import os
import sys


def usable_cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def threads_per_worker(workers: int) -> int | None:
    """OpenMP threads for each of `workers` processes on this machine's cores; None for one worker (no limit)."""
    if workers <= 1:
        return None
    return max(1, usable_cores() // workers)


def share_cores(threads: int | None) -> None:
    """Limit this process's OpenMP (and torch) threads to `threads`, unless OMP_NUM_THREADS is set already."""
    if threads is None or "OMP_NUM_THREADS" in os.environ:
        return
    os.environ["OMP_NUM_THREADS"] = str(threads)  # read when torch (or another OpenMP library) loads
    torch = sys.modules.get("torch")
    if torch is not None:  # loaded before the call (a forked or reused process)
        torch.set_num_threads(threads)
